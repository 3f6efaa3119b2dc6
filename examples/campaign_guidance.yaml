# Guidance laws against sea state: the three MARV_GUIDANCE laws on the triangle course, in calm
# water and two sheltered-coast sea states whose directions are drawn per seed (the same draw for
# every law, so the laws are compared in the same waves).
#   marv campaign examples/campaign_guidance.yaml --out guidance-campaign
name: guidance-vs-sea-state
missions: [../missions/trekant.plan]
guidance: [pure_pursuit, los, ilos]
params:
  MARV_LOS_LA: 20            # a fixed value for every run; a list makes it a factor
sea_states:
  calm: {}
  moderate:
    waves: {hs: 0.5, period: 3.0, from_deg: {uniform: [0, 360]}}
    wind: {speed: 5.0, from_deg: {uniform: [0, 360]}}
    current: {speed: 0.2, toward_deg: {uniform: [0, 360]}}
  rough:
    waves: {hs: 1.0, period: 4.0, from_deg: {uniform: [0, 360]}}
    wind: {speed: 10.0, from_deg: {uniform: [0, 360]}}
    current: {speed: {uniform: [0.2, 0.5]}, toward_deg: {uniform: [0, 360]}}
seeds: 4
time_limit_s: 300            # wall seconds per run; a runaway run is stopped and recorded as failed
duration_s: 900              # simulated seconds; a run still going then ends not completed
