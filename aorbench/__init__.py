"""aorbench: the shared problem code of the viewpoint-planning replication suite.

- :mod:`aorbench.env`: the vectorised environment (docs/design.md section 1);
- :mod:`aorbench.tracks`: one arm/split of a data set as tensors;
- :mod:`aorbench.evaluate`: the one evaluator (section 4);
- :mod:`aorbench.policy`: the policy interface and policy files;
- :mod:`aorbench.dataset`: the data set schema (:class:`~aorbench.dataset.BeliefDataset`);
- :mod:`aorbench.gym_env`: the Gymnasium environments on a data set object; registered here as
  ``aor/ViewpointPlanning-v0`` through the facade :mod:`aorgym`, which resolves data set names.
"""

import gymnasium

__version__ = "0.1.0"

ENV_ID = "aor/ViewpointPlanning-v0"

# String entry points: registering imports nothing. gymnasium.make imports aorgym, the facade above
# the core and data/ that resolves data set names; no module of the core imports it (docs/design.md).
if ENV_ID not in gymnasium.registry:
    gymnasium.register(
        id=ENV_ID,
        entry_point="aorgym:ViewpointPlanningEnv",
        vector_entry_point="aorgym:ViewpointPlanningVectorEnv",
    )
