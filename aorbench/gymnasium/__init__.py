"""The MuJoCo / Gymnasium family of the core, used by the thesis study and the validation against
Stable-Baselines3 (docs/gymnasium.md): the Reacher task of the thesis
(:mod:`~aorbench.gymnasium.reacher`), the labelled FrankaReacher reconstruction
(:mod:`~aorbench.gymnasium.franka_reacher`) and the bridge that gives a Gymnasium vector env the
methods' env interface (:mod:`~aorbench.gymnasium.gym_bridge`). The viewpoint env's own Gymnasium
facade (:mod:`aorbench.gym_env`) is part of the viewpoint-planning core, not of this family."""
