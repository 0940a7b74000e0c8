"""aorbench: the shared problem code of the viewpoint-planning replication suite.

- :mod:`aorbench.env`: the vectorised environment (DESIGN.md section 1);
- :mod:`aorbench.tracks`: one arm/split of a data set as tensors;
- :mod:`aorbench.evaluate`: the one evaluator (section 4);
- :mod:`aorbench.policy`: the policy interface and policy files;
- :mod:`aorbench.gym_env`: the Gymnasium environments, registered here as ``aor/ViewpointPlanning-v0``.
"""

import gymnasium

__version__ = "0.1.0"

ENV_ID = "aor/ViewpointPlanning-v0"

# String entry points: registering imports nothing heavy; gymnasium.make imports aorbench.gym_env.
if ENV_ID not in gymnasium.registry:
    gymnasium.register(
        id=ENV_ID,
        entry_point="aorbench.gym_env:ViewpointPlanningEnv",
        vector_entry_point="aorbench.gym_env:ViewpointPlanningVectorEnv",
    )
