"""
Gymnasium's ant made the HIRO release's (its motor torques, or all of it), for Gymnasium-Robotics' ``AntMaze`` envs.

Gymnasium's ``ant.xml`` (the ant of Gymnasium-Robotics' AntMaze) drives each of its eight joints with
``gear="150"`` from controls in [-1, 1]: torques up to ±150. The release's ant (:class:`sb3_hiro_envs.AntAgent`)
has torques up to ±30. At ±150, random controls (an agent's, early in training) throw the ant onto its back,
where it cannot walk and where Gymnasium-Robotics' maze does not end the episode; at ±30 the same controls
leave it on its feet. Two ways to give Gymnasium's ant gear 30, the actions still in [-1, 1]:

- :class:`ActuatorGear`, a wrapper that sets the gear of the made env's model (``env_wrapper`` in rl-zoo3's
  hyperparameters; ``ActuatorGear(gym.make("AntMaze_UMaze-v5"))``);
- :func:`gymnasium_ant_xml`, an ``ant.xml`` with that gear, for the env's own ``xml_file`` argument
  (``gym.make("AntMaze_UMaze-v5", xml_file=gymnasium_ant_xml())``, or ``--env-kwargs`` of a script).

The release's ant differs from Gymnasium's in two more ways: its timestep is 0.02 (Gymnasium's 0.01), so that
at the frame skip of 5 that both use an env step lasts 0.1 s, as the paper's, where Gymnasium-Robotics' lasts
0.05 s; and its contacts are softer. :func:`release_ant_xml` (for ``xml_file``) and :class:`ReleaseAnt` (a
wrapper) give the maze the release's whole ant.
"""

from __future__ import annotations

import math
import re
from os import path
from typing import Any

import gymnasium as gym
import numpy as np

from sb3_hiro_envs.core import cached_model_path

#: the release's torque range (±30) as a gear on Gymnasium's controls in [-1, 1]
RELEASE_ANT_GEAR = 30.0
#: the release's ant.xml: its timestep (Gymnasium's: 0.01) and its contacts' solimp (MuJoCo's default: 0.9 0.95 0.001)
RELEASE_ANT_TIMESTEP = 0.02
RELEASE_ANT_SOLIMP = (0.8, 0.8, 0.01)
#: Gymnasium's ant.xml has eight motors, one per joint
_ANT_JOINTS = tuple(f"{part}_{leg}" for leg in range(1, 5) for part in ("hip", "ankle"))
_ANT_MOTORS = len(_ANT_JOINTS)
_MOTOR_GEAR = re.compile(r'(<motor [^>]*gear=")[^"]*"')


def _check_gear(gear: Any) -> float:
    if isinstance(gear, bool) or not isinstance(gear, (int, float)) or not math.isfinite(gear) or gear <= 0:
        raise ValueError(f"gear must be a positive finite number (the release's ant: {RELEASE_ANT_GEAR}), got {gear!r}")
    return float(gear)


def gymnasium_ant_xml(gear: float = RELEASE_ANT_GEAR) -> str:
    """
    Path of Gymnasium's ``ant.xml`` with every motor's gear set to ``gear``, the rest as it is.

    The file lives in this package's folder of generated MJCF files (named by its content, shared by the
    processes of a run), and is written again if it is gone.

    :param gear: the motors' gear (torque per unit of control)
    :return: the file's path, for Gymnasium-Robotics' ``AntMaze`` ``xml_file`` argument
    """
    gear = _check_gear(gear)

    def build() -> str:
        import gymnasium.envs.mujoco.ant_v5 as ant

        with open(path.join(path.dirname(ant.__file__), "assets", "ant.xml")) as file:
            xml, motors = _MOTOR_GEAR.subn(rf'\g<1>{gear:g}"', file.read())
        if motors != _ANT_MOTORS:
            raise RuntimeError(f"expected {_ANT_MOTORS} motors in Gymnasium's ant.xml, found {motors}")
        return xml

    return cached_model_path(("gymnasium_ant_gear", f"{gear:g}"), build)


def release_ant_xml() -> str:
    """
    Path of the release's ``ant.xml`` (this package's, that of :class:`sb3_hiro_envs.AntAgent`), for
    Gymnasium-Robotics' ``AntMaze`` ``xml_file`` argument.

    In that maze the ant then moves as this package's own ant (dt 0.1, torques ±30, the release's contacts), its
    actions in [-30, 30] (the release's control range, gear 1) rather than [-1, 1].

    :return: the file's path
    """
    return path.join(path.dirname(path.abspath(__file__)), "assets", "ant.xml")


def mujoco_agent(env: gym.Env) -> Any:
    """The MuJoCo env that an env's actions drive (its ``model`` and ``data``): Gymnasium-Robotics' ``ant_env`` /
    ``point_env``, else the env itself (unwrapped)."""
    unwrapped = env.unwrapped
    agent = next((getattr(unwrapped, name) for name in ("ant_env", "point_env") if hasattr(unwrapped, name)), unwrapped)
    if not hasattr(getattr(agent, "model", None), "actuator_gear") or getattr(agent, "data", None) is None:
        raise ValueError(f"{env.spec.id if env.spec else env} is not a MuJoCo env: it has no MuJoCo model and data")
    return agent


def mujoco_model(env: gym.Env) -> Any:
    """The MuJoCo model that an env's actions drive (:func:`mujoco_agent`'s)."""
    return mujoco_agent(env).model


class ActuatorGear(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """
    Sets the gear of every actuator of the env's MuJoCo model: the torque (force) per unit of action.

    On Gymnasium-Robotics' AntMaze (Gymnasium's ant, gear 150) the default, 30, gives the release's torques of
    ±30 for the same actions in [-1, 1]. The model is changed in place when the wrapper is built, so every
    episode of the env has the new gear; the observation and action spaces are the env's own.

    :param env: a MuJoCo env (Gymnasium-Robotics' mazes: the agent's model)
    :param gear: the actuators' gear
    """

    def __init__(self, env: gym.Env, gear: float = RELEASE_ANT_GEAR) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, gear=gear)  # env.spec can make the wrapped env again
        gym.Wrapper.__init__(self, env)
        self.gear = _check_gear(gear)
        mujoco_model(env).actuator_gear[:, 0] = self.gear


class ReleaseAnt(ActuatorGear):
    """
    Gives Gymnasium's ant (Gymnasium-Robotics' AntMaze) the release's whole ant: the torques of ±30 (gear 30, the
    actions still in [-1, 1]), the timestep 0.02, so that an env step lasts 0.1 s as the paper's (Gymnasium's:
    0.05 s), and the release's softer contacts (solimp 0.8 0.8 0.01 on every geom, the maze's walls too, as in the
    release, whose defaults apply to the whole model).

    The same ant as :func:`release_ant_xml` as ``xml_file``, where the actions are in [-30, 30] instead. The model
    is changed in place when the wrapper is built; the spaces are the env's own, and ``metadata["render_fps"]``
    follows the new step (a video plays at the ant's speed).

    :param env: Gymnasium-Robotics' AntMaze (any env whose MuJoCo model is Gymnasium's ant)
    """

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)  # its own arguments (none); the first record is kept
        model = mujoco_model(env)
        name = env.spec.id if env.spec else env
        joints = {model.joint(model.actuator_trnid[a, 0]).name for a in range(model.nu)}
        if model.nu != _ANT_MOTORS or joints != set(_ANT_JOINTS):
            raise ValueError(
                f"ReleaseAnt needs Gymnasium's ant, whose {_ANT_MOTORS} motors drive the joints {', '.join(_ANT_JOINTS)}; "
                f"{name}'s {model.nu} actuators drive {sorted(joints)}"
            )
        if not np.array_equal(model.actuator_ctrlrange, np.tile([-1.0, 1.0], (model.nu, 1))):
            raise ValueError(
                f"ReleaseAnt needs Gymnasium's ant, whose controls are in [-1, 1]; {name}'s are in "
                f"{model.actuator_ctrlrange.tolist()} (the release's ant already has its torques of ±30 as controls)"
            )
        super().__init__(env, gear=RELEASE_ANT_GEAR)
        model.opt.timestep = RELEASE_ANT_TIMESTEP
        model.geom_solimp[:, :3] = RELEASE_ANT_SOLIMP
        self.metadata = {**env.metadata, "render_fps": round(1.0 / mujoco_agent(env).dt)}
