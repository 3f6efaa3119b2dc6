# FOLLOW against the lead's speed and manoeuvres, its report rate and latency, and the sea: the
# WaveRunner starts 30 m astern of the simulated lead rescue boat and follows it in FOLLOW
# (`marv sitl --lead`); every run scores the offset error against the lead's true position
# (from warmup_s on), the smallest true separation and the report age.
#   marv campaign examples/campaign_follow.yaml --out follow-campaign
name: follow-lead
lead:
  missions: [../missions/lead/straight.waypoints, ../missions/lead/turns90.waypoints,
             ../missions/lead/stop_and_go.waypoints]
  speed: [3, 8, 15]          # m/s on the legs the lead's mission gives no speed
  rate_hz: [1, 5, 10]        # position reports per second
  latency_s: [0, 0.2, 0.5]   # radio latency
  loss: 0.02                 # share of packets lost
  noise_m: 0.3               # GNSS position noise per axis
  warmup_s: 60               # the catching up after a start from rest is not scored
models: [../params/marv_fitted.yaml]   # the fitted hull has the reverse bucket FOLLOW backs off with
params:
  MARV_THR_MAX: 80           # a 12-15 m/s lead needs more than the conservative 50 %
  MARV_SPEED_MAX: 18
sea_states:
  calm: {}
  moderate:
    waves: {hs: 0.5, period: 4.0, from_deg: {uniform: [0, 360]}}
    wind: {speed: 8.0, from_deg: {uniform: [0, 360]}}
    current: {speed: 0.5, toward_deg: {uniform: [0, 360]}}
seeds: 1
time_limit_s: 900            # wall seconds per run
duration_s: 300              # simulated seconds per run: FOLLOW runs until stopped
