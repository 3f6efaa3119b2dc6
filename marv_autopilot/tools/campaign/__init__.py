"""Campaigns: many seeded lockstep SITL runs over a grid or random sweep of factors, on Dask.

``spec`` reads and checks the YAML, ``design`` expands it into runs fixed by their ids,
``execute`` runs them on a Dask client, ``results`` keeps the table, ``summary`` sums it up.
"""

from marv_autopilot.tools.campaign.design import Run, command_line, expand, sitl_command, sitl_options
from marv_autopilot.tools.campaign.spec import CampaignSpec, CampaignSpecError, load_spec, parse_spec

__all__ = ["CampaignSpec", "CampaignSpecError", "Run", "command_line", "expand", "load_spec", "parse_spec",
           "sitl_command", "sitl_options"]
