"""The Jaco tasks as TorchRL environments.

``JacoEnv`` drives a dm_control composer environment directly (no ``DMControlWrapper``):
it reads the two cameras from composer and computes proprioception and features straight
from the simulator, so the TorchRL layer adds little to the cost of a step.

Observation keys (all at the root of the tensordict, and under ``"next"``), in the layout
of :mod:`srl.envs.layout`:

* ``pixels_front``, ``pixels_hand``: ``uint8`` images, **HWC** ``(size, size, 3)``;
* ``proprio``: ``float32`` ``(36,)``: sin and cos of the 6 arm joint angles (12), arm joint
  velocities (6), finger joint positions (3) and velocities (3), pinch-site position (3)
  and rotation matrix (9);
* ``features`` (``obs="features"`` or ``"both"``): ``float32``, per prop its position,
  quaternion, linear and angular velocity and position minus the grip point (16), then
  per goal point its position and position minus the grip point (6). The grip point is
  the hand's centre line at the pinch site's height: the fingers close around it;
* ``success``: whether this state is a success (the reward is ``float(success)``);
  ``solved``: whether the episode has been solved (success held for ``success_hold``
  steps); see :mod:`srl.envs.success`;
* ``expert_action`` (``expert=True``): the scripted expert's clean action in this state;
* whatever keys a ``behaviour`` hook adds (see :class:`BehaviourHook`).
"""

from __future__ import annotations

import os
from typing import Literal, Protocol

import numpy as np
import torch
from dm_control import composer, mjcf
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, TensorSpec, Unbounded
from torchrl.envs import EnvBase

from srl.envs import cameras, gl
from srl.envs.layout import (
    FEATURES_KEY,
    IMAGE_SIZE,
    OBS_KEYS,
    PIXEL_KEYS,
    PROPRIO_DIM,
    PROPRIO_KEY,
)
from srl.envs.layout import features_dim as _features_dim
from srl.envs.success import SuccessTracker
from srl.envs.tasks import get_task

ObsType = Literal["pixels", "features", "both"]
OBS_TYPES = tuple(OBS_KEYS)  # ("pixels", "features", "both"), as ObsType spells them
_CAMERAS = dict(zip(PIXEL_KEYS, (cameras.FRONT, cameras.HAND), strict=True))


class BehaviourHook(Protocol):
    """A behaviour policy that runs inside the env, beside the expert.

    Data generation uses one (``srl.data.behaviour.BehaviourMix``) to perturb the simulator
    and to emit what the behaviour policy does; the env knows only these four calls.
    ``reset`` runs before the simulator resets (so the hook can seed it), ``before_step``
    before each simulator step (to apply external forces), and ``observe`` after each
    reset and step, with the expert's clean action; its output joins the observation.
    """

    def specs(self, env: JacoEnv) -> dict[str, TensorSpec]: ...

    def reset(self, env: JacoEnv) -> None: ...

    def before_step(self, env: JacoEnv) -> None: ...

    def observe(self, env: JacoEnv, expert_action: np.ndarray) -> dict[str, torch.Tensor]: ...


class JacoEnv(EnvBase):
    """A Jaco manipulation task with binary success reward, as a TorchRL env.

    Args:
        task: a key of :data:`srl.envs.tasks.TASKS`.
        obs: ``"pixels"`` (both cameras + proprio), ``"features"`` (proprio + object
            state, nothing rendered) or ``"both"``.
        seed: seeds the task's initial-state distribution.
        image_size: side of the square camera images.
        max_steps: truncation length (400 in the paper).
        steps_after_success: termination delay after being solved (20 in the paper).
        success_hold: consecutive successful steps that count as solved.
        expert: also output ``expert_action``, the scripted expert's action.
        behaviour: a :class:`BehaviourHook` that runs inside the env (implies ``expert``).
        render_threads: threads of Mesa's llvmpipe software renderer in this process
            (``LP_NUM_THREADS``; set before the first render). 1 suits one env per worker
            process; ``None`` keeps Mesa's default (one per core).
        device: where output tensors live.

    Examples:
        >>> from srl.envs import make_env
        >>> env = make_env("lift", obs="features", seed=0)
        >>> td = env.rollout(5)
        >>> td["next", "reward"].shape
        torch.Size([5, 1])
    """

    def __init__(
        self,
        task: str = "box",
        *,
        obs: ObsType = "pixels",
        seed: int | None = None,
        image_size: int = IMAGE_SIZE,
        max_steps: int = 400,
        steps_after_success: int = 20,
        success_hold: int = 5,
        expert: bool = False,
        behaviour: BehaviourHook | None = None,
        render_threads: int | None = None,
        device: str | torch.device = "cpu",
    ) -> None:
        self.spec_ = get_task(task)
        if obs not in OBS_TYPES:
            raise ValueError(f"obs must be one of {OBS_TYPES}, got {obs!r}.")
        if isinstance(image_size, bool) or not isinstance(image_size, int) or image_size <= 0:
            raise ValueError(f"image_size must be a positive integer, got {image_size!r}.")
        self.tracker = SuccessTracker(success_hold, steps_after_success, max_steps)
        self.task_name, self.obs_type, self.image_size = task, obs, image_size
        self.use_pixels = obs in ("pixels", "both")
        self.use_features = obs in ("features", "both")
        gl.check_backend()
        if render_threads is not None:
            os.environ["LP_NUM_THREADS"] = str(int(render_threads))
        super().__init__(device=device, batch_size=torch.Size([]))

        composer_task = self.spec_.build()
        cameras.configure_cameras(composer_task, size=image_size, enabled=self.use_pixels)
        _disable_state_observables(composer_task)
        try:
            # Building the environment renders the cameras once.
            self._env = composer.Environment(
                composer_task,
                time_limit=float("inf"),  # JacoEnv counts steps itself
                random_state=seed,
                strip_singleton_obs_buffer_dim=True,
                recompile_mjcf_every_episode=self.spec_.recompile_every_episode,
            )
        except Exception as error:
            # A GL stack that cannot render fails in many different ways (a FatalError,
            # an AttributeError inside PyOpenGL, a GLFWError): say what to do instead.
            if self.use_pixels:
                raise gl.rendering_error(error) from error
            raise
        self.behaviour = behaviour
        self.expert = self.spec_.make_expert(self._env) if expert or behaviour is not None else None
        self._env.reset()
        self._bind()
        self._make_specs()
        if seed is not None:
            self.set_seed(seed)

    # ------------------------------------------------------------------ dm_control access
    @property
    def composer_env(self) -> composer.Environment:
        """The underlying dm_control environment (privileged, for experts and tests)."""
        return self._env

    @property
    def physics(self) -> mjcf.Physics:
        return self._env.physics

    @property
    def task(self) -> composer.Task:
        return self._env.task

    @property
    def num_props(self) -> int:
        """How many props ``features`` describes (16 entries each, before the goal points)."""
        return len(self._prop_qpos)

    @property
    def num_goals(self) -> int:
        """How many goal points ``features`` describes (6 entries each, after the props)."""
        return len(self._targets())

    def success_now(self) -> bool:
        """Ground-truth success of the current simulator state."""
        return bool(self.spec_.success(self._env.task, self._env.physics))

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        action = self._env.action_spec()
        self.action_spec = Bounded(
            low=torch.tensor(action.minimum, dtype=torch.float32),
            high=torch.tensor(action.maximum, dtype=torch.float32),
            shape=action.shape,
            dtype=torch.float32,
            device=self.device,
        )
        obs = {PROPRIO_KEY: Unbounded((PROPRIO_DIM,), dtype=torch.float32, device=self.device)}
        flag = Categorical(2, shape=(1,), dtype=torch.bool, device=self.device)
        obs["success"], obs["solved"] = flag, flag.clone()
        if self.use_pixels:
            size = self.image_size
            for key in PIXEL_KEYS:
                obs[key] = Bounded(0, 255, (size, size, 3), dtype=torch.uint8, device=self.device)
        if self.use_features:
            dim = _features_dim(self.num_props, self.num_goals)
            obs[FEATURES_KEY] = Unbounded((dim,), dtype=torch.float32, device=self.device)
        if self.expert is not None:
            obs["expert_action"] = self.action_spec.clone()
        if self.behaviour is not None:
            obs.update(self.behaviour.specs(self))
        self.observation_spec = Composite(obs, device=self.device)
        self.reward_spec = Unbounded((1,), dtype=torch.float32, device=self.device)
        self.done_spec = Composite(
            {key: flag.clone() for key in ("done", "terminated", "truncated")}, device=self.device
        )

    # ------------------------------------------------------------------ simulator reads
    def _bind(self) -> None:
        """Caches simulator indices (they change only if the model recompiles)."""
        physics, task = self._env.physics, self._env.task
        self._arm_qpos = physics.bind(task.arm.joints).qposadr.astype(int)
        self._arm_dof = physics.bind(task.arm.joints).dofadr.astype(int)
        self._hand_qpos = physics.bind(task.hand.joints).qposadr.astype(int)
        self._hand_dof = physics.bind(task.hand.joints).dofadr.astype(int)
        self._tcp = physics.model.name2id(task.hand.tool_center_point.full_identifier, "site")
        self._grip = physics.model.name2id(task.hand.grip_site.full_identifier, "site")
        self._prop_qpos, self._prop_dof = [], []
        for prop in self.spec_.props(task):
            joint = mjcf.get_frame_freejoint(prop.mjcf_model)
            bound = physics.bind(joint)
            self._prop_qpos.append(int(bound.qposadr))
            self._prop_dof.append(int(bound.dofadr))

    def _targets(self) -> np.ndarray:
        return np.asarray(self.spec_.targets(self._env.task, self._env.physics)).reshape(-1, 3)

    def _proprio(self) -> np.ndarray:
        data = self._env.physics.data
        q = data.qpos[self._arm_qpos]
        return np.concatenate(
            [
                np.sin(q),
                np.cos(q),
                data.qvel[self._arm_dof],
                data.qpos[self._hand_qpos],
                data.qvel[self._hand_dof],
                data.site_xpos[self._tcp],
                data.site_xmat[self._tcp],
            ]
        )

    def _features(self) -> np.ndarray:
        data = self._env.physics.data
        # The grip point: on the hand's centre line (grip site), at the pinch site's height.
        # The fingers close around it, so the experts put grasp points there.
        grip = data.site_xpos[self._grip].copy()
        grip[2] = data.site_xpos[self._tcp][2]
        parts = []
        for qadr, dadr in zip(self._prop_qpos, self._prop_dof, strict=True):
            pos = data.qpos[qadr : qadr + 3]
            parts += [data.qpos[qadr : qadr + 7], data.qvel[dadr : dadr + 6], pos - grip]
        for point in self._targets():
            parts += [point, point - grip]
        return np.concatenate(parts)

    def _observe(self, timestep, success: bool) -> dict:
        out = {
            PROPRIO_KEY: torch.from_numpy(self._proprio().astype(np.float32)),
            "success": torch.tensor([success]),
            "solved": torch.tensor([self.tracker.solved]),
        }
        if self.use_pixels:
            for key, camera in _CAMERAS.items():
                out[key] = torch.from_numpy(timestep.observation[camera].copy())
        if self.use_features:
            out[FEATURES_KEY] = torch.from_numpy(self._features().astype(np.float32))
        if self.expert is not None:
            expert_action = self.expert.act()
            out["expert_action"] = torch.from_numpy(expert_action.astype(np.float32))
            if self.behaviour is not None:
                out.update(self.behaviour.observe(self, expert_action))
        return out

    # ------------------------------------------------------------------ EnvBase API
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        if self.behaviour is not None:
            self.behaviour.reset(self)
        timestep = self._env.reset()
        if self.spec_.recompile_every_episode:
            self._bind()
        self.tracker.reset()
        if self.expert is not None:
            self.expert.reset()
        out = self._observe(timestep, self.success_now())
        out.update(_flags(False, False))
        return TensorDict(out, batch_size=(), device=self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action").detach().cpu().numpy().astype(np.float64)
        if self.behaviour is not None:
            self.behaviour.before_step(self)
        timestep = self._env.step(action)
        # Every task's composer reward is 1 exactly on success (custom tasks return the
        # success itself, dm_control's `rewards.tolerance` is 1 inside its bounds), so the
        # reward composer already computed saves evaluating the success twice.
        success = bool(timestep.reward >= 1.0 - 1e-6)
        terminated, truncated = self.tracker.update(success)
        out = self._observe(timestep, success)
        out["reward"] = torch.tensor([float(success)], dtype=torch.float32)
        out.update(_flags(terminated, truncated))
        return TensorDict(out, batch_size=(), device=self.device)

    def _set_seed(self, seed: int | None) -> None:
        if seed is not None:
            # The composer env hands its RandomState to every initializer; reseed in place.
            self._env.random_state.seed(int(seed) % 2**32)

    def close(self, *, raise_if_closed: bool = True) -> None:
        self._env.close()
        super().close(raise_if_closed=raise_if_closed)


def _flags(terminated: bool, truncated: bool) -> dict:
    return {
        "done": torch.tensor([terminated or truncated]),
        "terminated": torch.tensor([terminated]),
        "truncated": torch.tensor([truncated]),
    }


def _disable_state_observables(task: composer.Task) -> None:
    """Turns off composer's proprio and pose observables: JacoEnv reads physics itself."""
    for entity in task.root_entity.iter_entities():
        for observable in entity.observables.as_dict().values():
            observable.enabled = False


def make_env(task: str = "box", *, obs: ObsType = "pixels", seed: int | None = None, **kwargs):
    """Builds a :class:`JacoEnv`; picklable as ``functools.partial(make_env, ...)``.

    Keyword arguments are those of :class:`JacoEnv`.
    """
    return JacoEnv(task, obs=obs, seed=seed, **kwargs)
