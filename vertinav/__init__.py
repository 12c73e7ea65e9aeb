"""vertinav: train and fly drones through cluttered 3D spaces with deep RL (MuJoCo, TorchRL, ROS 1).

``import vertinav`` registers the Gymnasium id ``vertinav/DroneNav-v0`` (its entry point is imported
only by ``gymnasium.make``, so this import stays light).
"""


def _register_gymnasium():
    try:
        import gymnasium
    except ImportError:  # gymnasium is a dependency; without it there is nothing to register
        return
    if "vertinav/DroneNav-v0" not in gymnasium.registry:
        gymnasium.register(id="vertinav/DroneNav-v0", entry_point="vertinav.envs.gym_env:DroneNavGymEnv",
                           max_episode_steps=None)


_register_gymnasium()
