"""aorbench: the shared problem code of the viewpoint-planning replication suite.

- :mod:`aorbench.env`: the vectorised environment (DESIGN.md section 1);
- :mod:`aorbench.tracks`: one arm/split of a data set as tensors;
- :mod:`aorbench.evaluate`: the one evaluator (section 4);
- :mod:`aorbench.policy`: the policy interface and policy files;
- :mod:`aorbench.gym_env`: the Gymnasium registration ``aor/ViewpointPlanning-v0``.
"""

from aorbench.gym_env import register as _register_gym

__version__ = "0.1.0"

_register_gym()
