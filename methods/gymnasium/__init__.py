"""Methods of the Gymnasium studies only (the thesis and the validation), not registered in
:data:`methods.METHOD_MODULES`: the textbook PPO (:mod:`~methods.gymnasium.ppo`)."""
