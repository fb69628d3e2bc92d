"""The behaviour mix that dataset generation logs: a scripted stand-in for a learning agent.

Episode k of a dataset follows a plan drawn from (seed, k) alone; early episodes are worse
than late ones. States are perturbed (pushes, pauses), labels stay the expert's own.

Each episode runs one *variant* of the task's scripted expert, from one of three groups:

* ``expert``: the expert itself;
* ``suboptimal``: the expert slowed down (``slow``), detoured through a random waypoint
  first (``detour``), grasping 60-90 degrees off (``turned_grasp``, where the fingers
  still turn the prop into the grip), losing its grip once on the way (``slip``; it then
  grasps again) or interrupted by a stretch of smooth random actions (``random``); these
  often succeed;
* ``failure``: near-misses that rarely succeed: a grasp too high (``high_grasp``) or
  turned where the yaw matters (``wrong_yaw``), a goal 6-12 cm off (``wrong_target``),
  letting go in mid-air and leaving (``early_release``), the arm freezing for good
  (``stall``).

On top, every episode gets external pushes on the hand or a prop through
``xfrc_applied`` (state perturbations: the action stays the behaviour's own), optional
short pauses (arm still, grip held; off by default, since a BC probe showed their labels
do not follow from the state) and Gaussian action noise of at most 0.05 of each action
bound. With
progress p = k / total_episodes, the failure probability falls so that the expected
success fraction moves linearly across ``success_band`` (30% to 70% by default), and
the sub-optimal share, the noise, the pushes and the pauses fall too.

:class:`BehaviourMix` is a :class:`srl.envs.jaco_env.BehaviourHook`: the env runs it
beside its clean expert and emits :data:`BEHAVIOUR_KEYS`; :class:`BehaviourPolicy` then
executes ``behaviour_action``, so the logged ``action`` is exactly what ran, and
``expert_action`` is the clean expert's action in the same state (its phase timers keep
running, so after long overrides it is a closed-loop expert's, not the original plan's).
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Literal

import numpy as np
import torch
from dm_control import mjcf
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.data import Categorical, TensorSpec, Unbounded

from srl.envs.experts.base import FINGERS_CLOSE, FINGERS_OPEN, Expert
from srl.envs.tasks import TASKS

Group = Literal["expert", "suboptimal", "failure"]
#: Keys the env emits with a :class:`BehaviourMix` (each ``(1,)`` but the action).
BEHAVIOUR_KEYS = (
    "behaviour_action",
    "behaviour_code",
    "behaviour_push",
    "behaviour_variant",
    "behaviour_episode",
)
#: Expert phases in which the prop is held off its support.
GRIP_PHASES = ("lift", "carry", "lower")
#: Pushes on a prop only start while it is this far from the pinch site (m), so they move
#: the object's pose rather than knock it out of a grasp.
PROP_PUSH_CLEARANCE = 0.06
_GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0
# Smooth random actions: an AR(1) (discretised Ornstein-Uhlenbeck) process.
_OU_THETA, _OU_STD = 0.15, 0.5


class BehaviourCode(enum.IntEnum):
    """What produced ``behaviour_action`` at a step (``behaviour_code``)."""

    SCRIPTED = 0  # the episode's scripted program: the expert, or its variant
    SLOW = 1  # arm velocities scaled down
    DETOUR = 2  # the expert's controller heading for a random waypoint
    PAUSE = 3  # arm still, grip held, for a few steps
    STALL = 4  # arm still, grip held, for the rest of the episode
    RANDOM = 5  # smooth random actions
    RELEASE = 6  # fingers opened on a held prop (slip, early release)


def _lerp(pair: tuple[float, float], p: float) -> float:
    return pair[0] + (pair[1] - pair[0]) * p


@dataclass(frozen=True)
class BehaviourConfig:
    """Shape of the learning-progress schedule; each pair is (value at p=0, value at p=1).

    Attributes:
        success_band: target success fraction at the start and the end of the dataset;
            the failure-variant probability is ``1 - target(p) / ok_success``.
        ok_success: expected success fraction of expert and sub-optimal episodes under
            the overlays (measured on the six tasks, docs/results/behaviour.md).
        suboptimal: share of the non-failure episodes that run a sub-optimal variant.
        noise: Gaussian action noise, a fraction of each action bound (at most 0.05).
        pushes: mean number of external pushes per episode (Poisson).
        pauses: mean number of pauses per episode (Poisson).
    """

    success_band: tuple[float, float] = (0.3, 0.7)
    ok_success: float = 0.95
    suboptimal: tuple[float, float] = (0.2, 0.05)
    noise: tuple[float, float] = (0.05, 0.01)
    pushes: tuple[float, float] = (1.5, 0.5)
    pauses: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        checks = {
            "success_band": (self.success_band, 0.0, 1.0),
            "suboptimal": (self.suboptimal, 0.0, 1.0),
            "noise": (self.noise, 0.0, 0.05),
            "pushes": (self.pushes, 0.0, 10.0),
            "pauses": (self.pauses, 0.0, 10.0),
        }
        for key, (pair, low, high) in checks.items():
            if len(pair) != 2 or not all(low <= v <= high for v in pair):
                raise ValueError(f"{key} must be two numbers in [{low}, {high}], got {pair!r}.")
        if not 0.0 < self.ok_success <= 1.0:
            raise ValueError(f"ok_success must be in (0, 1], got {self.ok_success!r}.")

    def failure_probability(self, progress: float) -> float:
        return float(np.clip(1.0 - _lerp(self.success_band, progress) / self.ok_success, 0, 1))


# ---------------------------------------------------------------------------- the plan
@dataclass(frozen=True)
class Push:
    """An external force on the hand (``arm``: ``size`` in N) or a prop (``size`` in m/s²).

    A prop's force is its mass times ``size``: against the table's friction, 8-14 m/s²
    for two steps slide a brick 3-12 cm and the puck 2-8 cm.
    """

    step: int
    steps: int
    target: Literal["arm", "prop"]
    which: float  # which prop, as a fraction of the task's prop count
    direction: tuple[float, float, float]
    size: float


@dataclass(frozen=True)
class EpisodePlan:
    """Everything episode ``episode`` will do, drawn from (seed, episode) alone."""

    episode: int
    progress: float
    variant: str
    group: Group
    params: dict[str, float]
    noise: float
    pushes: tuple[Push, ...]
    pauses: tuple[tuple[int, int], ...]  # (first step, length)
    sim_seed: int
    noise_seed: int

    @property
    def variant_id(self) -> int:
        return VARIANT_IDS[self.variant]

    def as_dict(self) -> dict:
        """JSON-friendly, for the manifest or an episode table."""
        return asdict(self)


@dataclass
class _Run:
    """Per-episode state of a :class:`BehaviourMix`."""

    plan: EpisodePlan
    program: Expert
    private: bool
    rng: np.random.Generator
    t: int = 0
    held: int = 0
    done: bool = False  # a one-shot override (detour, slip, early release) has finished
    until: int = -1  # the step at which an ongoing slip ends
    ou: np.ndarray | None = None
    pushes: list = field(default_factory=list)  # (body id, force (3,), first step, end step)

    @property
    def params(self) -> dict[str, float]:
        return self.plan.params


# ---------------------------------------------------------------------------- variants
Program = Callable[[Expert, dict], None]
Step = Callable[[_Run, np.ndarray], tuple[np.ndarray, BehaviourCode]]


@dataclass(frozen=True)
class Variant:
    """One way of running a task's expert.

    Attributes:
        name: registry key, logged as the episode's variant.
        group: ``expert``, ``suboptimal`` or ``failure``.
        tasks: the tasks it applies to.
        draw: ``(rng, progress) -> params``.
        program: mutates a private copy of the expert at the episode start (a wrong
            grasp height, goal...); ``None`` runs the env's clean expert.
        step: ``(run, action) -> (action, code)``, overrides the program's action.
        private: run a private copy of the expert even without ``program`` (when
            ``step`` changes the expert's phase).
    """

    name: str
    group: Group
    tasks: tuple[str, ...]
    draw: Callable[[np.random.Generator, float], dict[str, float]] = lambda rng, p: {}
    program: Program | None = None
    step: Step | None = None
    private: bool = False


def _grip(action: np.ndarray) -> np.ndarray:
    """Finger commands that keep a grip the program holds, and hold still otherwise."""
    return action[6:] if action[6:].mean() >= 0.5 * FINGERS_CLOSE else np.zeros(3)


def _freeze(action: np.ndarray) -> np.ndarray:
    return np.r_[np.zeros(6), _grip(action)]


def _slow(run: _Run, action: np.ndarray):
    action[:6] *= run.params["scale"]
    return action, BehaviourCode.SLOW


def _detour(run: _Run, action: np.ndarray):
    if run.done:
        return action, BehaviourCode.SCRIPTED
    ctl = run.program.ctl
    waypoint = np.array([run.params["x"], run.params["y"], run.params["z"]])
    dq, err, _ = ctl.arm_action(waypoint, ctl.tcp()[1])  # keep the hand's orientation
    if err < 0.03 or run.t >= run.params["steps"]:
        run.done = True
        return action, BehaviourCode.SCRIPTED
    action[:6] = dq
    return action, BehaviourCode.DETOUR


def _stall(run: _Run, action: np.ndarray):
    if run.t < run.params["start"]:
        return action, BehaviourCode.SCRIPTED
    return _freeze(action), BehaviourCode.STALL


def _random(run: _Run, action: np.ndarray):
    start = run.params["start"]
    if not start <= run.t < start + run.params["length"]:
        return action, BehaviourCode.SCRIPTED
    high = run.program.ctl.high
    if run.ou is None:  # start from the program's own action, for a smooth onset
        run.ou = action / high
    scale = _OU_STD * np.sqrt(1.0 - (1.0 - _OU_THETA) ** 2)  # stationary std _OU_STD
    run.ou = (1.0 - _OU_THETA) * run.ou + scale * run.rng.standard_normal(9)
    return np.clip(run.ou, -1.0, 1.0) * high, BehaviourCode.RANDOM


def _slip(run: _Run, action: np.ndarray):
    if not run.done and run.held >= run.params["after"]:
        run.done, run.until = True, run.t + int(run.params["length"])
    if run.t < run.until:
        action[6:] = FINGERS_OPEN
        return action, BehaviourCode.RELEASE
    return action, BehaviourCode.SCRIPTED


def _early_release(run: _Run, action: np.ndarray):
    if run.done:
        return action, BehaviourCode.RELEASE
    if run.held >= run.params["after"]:
        # The program believes it is done: it opens the fingers and rises for good.
        program = run.program
        program.release_tcp, program.release_rot = program.ctl.tcp()
        program.set_phase("retreat")
        run.done = True
    return action, BehaviourCode.SCRIPTED


def _raise_grasp(expert: Expert, params: dict) -> None:
    expert.grasp_dz += params["dz"]


def _turn_grasp(expert: Expert, params: dict) -> None:
    grasp, c, s = expert.grasp, np.cos(params["yaw"]), np.sin(params["yaw"])
    turn = np.array([[c, -s], [s, c]])

    def turned(physics):
        centre, axis = grasp(physics)
        return centre, turn @ axis

    expert.grasp = turned


def _shift_goal(expert: Expert, params: dict) -> None:
    dist, angle = params["dist"], params["angle"]
    if hasattr(expert, "goal"):  # pick-and-place: the goal of the grasp point
        goal, shift = expert.goal, dist * np.array([np.cos(angle), np.sin(angle), 0.0])

        def shifted(physics):
            pos, yaw = goal(physics)
            return pos + shift, yaw

        expert.goal = shifted
    else:  # the push expert reads the target from its task
        expert.task = _ShiftedTarget(expert.task, np.copysign(dist, angle))


class _ShiftedTarget:
    """A ``slide`` task proxy whose target is ``side`` (m) off the first puck-target line.

    Sideways, since a puck pushed past the true target would cross it and succeed.
    """

    def __init__(self, task, side: float) -> None:
        self._task, self._side, self._shift = task, side, None

    def __getattr__(self, name):
        return getattr(self._task, name)

    def target_position(self, physics) -> np.ndarray:
        target = self._task.target_position(physics)
        if self._shift is None:
            line = target[:2] - np.asarray(self._task.puck.get_pose(physics)[0])[:2]
            normal = np.array([-line[1], line[0]]) / max(np.linalg.norm(line), 1e-6)
            self._shift = np.r_[self._side * normal, 0.0]
        return target + self._shift


def _turn(rng: np.random.Generator, p: float) -> dict:
    return {"yaw": rng.choice([-1.0, 1.0]) * rng.uniform(np.pi / 3, np.pi / 2)}


def _off_target(rng: np.random.Generator, p: float) -> dict:
    return {"dist": rng.uniform(0.06, 0.12), "angle": rng.uniform(-np.pi, np.pi)}


_ALL = tuple(TASKS)
_PICK = tuple(t for t in TASKS if t != "slide")
#: Every variant, by name; ``VARIANT_IDS`` gives its ``behaviour_variant`` code (by
#: position: record the names with a dataset, since adding a variant shifts them).
VARIANTS: dict[str, Variant] = {
    v.name: v
    for v in (
        Variant("expert", "expert", _ALL),
        Variant(
            "slow", "suboptimal", _ALL,
            draw=lambda rng, p: {"scale": rng.uniform(0.3, 0.5) + 0.2 * p},
            step=_slow,
        ),
        Variant(
            "detour", "suboptimal", _ALL,
            draw=lambda rng, p: {
                "x": rng.uniform(-0.15, 0.15), "y": rng.uniform(-0.15, 0.15),
                "z": rng.uniform(0.2, 0.35), "steps": int(rng.integers(30, 61)),
            },
            step=_detour,
        ),
        Variant(
            "slip", "suboptimal", tuple(t for t in _PICK if t != "lift"),
            draw=lambda rng, p: {"after": int(rng.integers(3, 25)), "length": int(rng.integers(6, 11))},
            step=_slip,
        ),
        Variant(
            "random", "suboptimal", _ALL,
            draw=lambda rng, p: {
                "start": int(rng.integers(0, 120)), "length": int(rng.integers(20, 60) + 60 * (1 - p)),
            },
            step=_random,
        ),
        Variant(
            "high_grasp", "failure", _PICK,
            draw=lambda rng, p: {"dz": rng.uniform(0.035, 0.06)},
            program=_raise_grasp,
        ),
        Variant(
            "turned_grasp", "suboptimal", ("box", "stack_banana", "lift"),
            draw=_turn,
            program=_turn_grasp,
        ),
        Variant("wrong_yaw", "failure", ("insertion",), draw=_turn, program=_turn_grasp),
        Variant(
            "wrong_target", "failure", tuple(t for t in _ALL if t != "lift"),
            draw=_off_target,
            program=_shift_goal,
        ),
        Variant(
            "early_release", "failure", _PICK,
            draw=lambda rng, p: {"after": int(rng.integers(3, 30))},
            step=_early_release,
            private=True,
        ),
        Variant(
            "stall", "failure", _ALL,
            draw=lambda rng, p: {"start": int(rng.integers(10, 80))},
            step=_stall,
        ),
    )
}  # fmt: skip
VARIANT_IDS = {name: i for i, name in enumerate(VARIANTS)}


def variants_for(task: str, group: Group | None = None) -> list[str]:
    """Names of the variants that apply to ``task`` (optionally of one group)."""
    return [v.name for v in VARIANTS.values() if task in v.tasks and group in (None, v.group)]


def _draw_push(rng: np.random.Generator) -> Push:
    if rng.random() < 0.5:  # the hand: about 1-8 cm of displacement
        angle = rng.uniform(-np.pi, np.pi)
        d = np.array([np.cos(angle), np.sin(angle), rng.uniform(-0.3, 0.5)])
        return Push(
            step=int(rng.integers(0, 250)), steps=3, target="arm", which=0.0,
            direction=tuple(float(x) for x in d / np.linalg.norm(d)),
            size=float(rng.uniform(100.0, 170.0)),
        )  # fmt: skip
    angle = rng.uniform(-np.pi, np.pi)
    return Push(
        step=int(rng.integers(0, 60)), steps=2, target="prop", which=float(rng.random()),
        direction=(float(np.cos(angle)), float(np.sin(angle)), 0.0),
        size=float(rng.uniform(8.0, 14.0)),
    )  # fmt: skip


def draw_plan(
    task: str, episode: int, *, seed: int, total_episodes: int, config: BehaviourConfig
) -> EpisodePlan:
    """The plan of episode ``episode``: a pure function of its arguments."""
    if task not in TASKS:
        raise ValueError(f"Unknown task {task!r}. Choose one of: {', '.join(TASKS)}.")
    plan_seq, sim_seq, noise_seq = np.random.SeedSequence([int(seed), int(episode)]).spawn(3)
    rng = np.random.default_rng(plan_seq)
    p = min(episode / total_episodes, 1.0)
    fail = config.failure_probability(p)
    sub = (1.0 - fail) * _lerp(config.suboptimal, p)
    # A Weyl sequence in k (golden ratio, equidistributed for any worker stride) rather
    # than i.i.d. draws: any run of a few dozen episodes then gets close to the expected
    # group shares, so small datasets sit in the success band too.
    u = (episode * _GOLDEN + np.random.default_rng(int(seed)).random()) % 1.0
    group: Group = "failure" if u < fail else "suboptimal" if u < fail + sub else "expert"
    names = variants_for(task, group)
    variant = VARIANTS[names[int(rng.integers(len(names)))]]
    params = {k: float(v) for k, v in variant.draw(rng, p).items()}
    pushes = tuple(_draw_push(rng) for _ in range(rng.poisson(_lerp(config.pushes, p))))
    pauses = tuple(
        (int(rng.integers(0, 300)), int(rng.integers(5, 21)))
        for _ in range(rng.poisson(_lerp(config.pauses, p)))
    )
    return EpisodePlan(
        episode=int(episode),
        progress=float(p),
        variant=variant.name,
        group=variant.group,
        params=params,
        noise=float(_lerp(config.noise, p)),
        pushes=pushes,
        pauses=pauses,
        sim_seed=int(sim_seq.generate_state(1)[0]),
        noise_seed=int(noise_seq.generate_state(1)[0]),
    )


# ---------------------------------------------------------------------------- the hook
class BehaviourMix:
    """Runs the planned behaviour inside a :class:`~srl.envs.JacoEnv` (a ``BehaviourHook``).

    Every reset starts the next episode index: ``first_episode``, then every
    ``stride``-th (worker ``w`` of ``n`` generates ``w, w + n, ...``). A reset that
    follows a reset with no step in between replays the same index, since collectors
    reset eagerly. The simulator is seeded from the plan, so episode k is the same
    whatever the env ran before. :meth:`seek` moves the counter (to resume).

    Args:
        task: the env's task (decides which variants apply).
        seed: the dataset's seed.
        total_episodes: the dataset's size; progress is ``episode / total_episodes``.
        first_episode: the index of the first episode this env generates.
        stride: the step between this env's episode indices.
        config: the schedule.

    Examples:
        >>> from srl.data.behaviour import BehaviourMix, BehaviourPolicy
        >>> from srl.envs import make_env
        >>> mix = BehaviourMix("lift", seed=0, total_episodes=100, first_episode=1, stride=4)
        >>> env = make_env("lift", obs="features", behaviour=mix)
        >>> td = env.rollout(5, BehaviourPolicy())
        >>> bool((td["action"] == td["behaviour_action"]).all()), int(td["behaviour_episode"][0])
        (True, 1)
    """

    def __init__(
        self,
        task: str,
        *,
        seed: int,
        total_episodes: int,
        first_episode: int = 0,
        stride: int = 1,
        config: BehaviourConfig | None = None,
    ) -> None:
        for key, value, low in (
            ("total_episodes", total_episodes, 1), ("first_episode", first_episode, 0),
            ("stride", stride, 1),
        ):  # fmt: skip
            if not isinstance(value, int) or value < low:
                raise ValueError(f"{key} must be an integer >= {low}, got {value!r}.")
        self.task, self.seed, self.total_episodes = task, int(seed), total_episodes
        self.stride, self.config = stride, config or BehaviourConfig()
        self._next = first_episode
        self._run: _Run | None = None
        self._pushed: set[int] = set()

    def plan(self, episode: int) -> EpisodePlan:
        """The plan of any episode of this dataset (no env needed)."""
        return draw_plan(
            self.task, episode, seed=self.seed, total_episodes=self.total_episodes,
            config=self.config,
        )  # fmt: skip

    @property
    def current(self) -> EpisodePlan | None:
        """The plan of the episode running now."""
        return None if self._run is None else self._run.plan

    def seek(self, episode: int) -> None:
        """Makes the next reset start episode ``episode``."""
        self._next, self._run = int(episode), None

    # ------------------------------------------------------------------ BehaviourHook
    def specs(self, env) -> dict[str, TensorSpec]:
        if env.task_name != self.task:
            raise ValueError(f"BehaviourMix for {self.task!r} attached to a {env.task_name!r} env.")
        device = env.device
        return {
            "behaviour_action": env.action_spec.clone(),
            "behaviour_code": Categorical(
                len(BehaviourCode), (1,), device=device, dtype=torch.int64
            ),
            "behaviour_push": Categorical(2, (1,), device=device, dtype=torch.bool),
            "behaviour_variant": Categorical(len(VARIANTS), (1,), device=device, dtype=torch.int64),
            "behaviour_episode": Unbounded((1,), device=device, dtype=torch.int64),
        }

    def reset(self, env) -> None:
        if self._run is not None and self._run.t == 0:
            episode = self._run.plan.episode  # reset again before any step: replay it
        else:
            episode, self._next = self._next, self._next + self.stride
        plan = self.plan(episode)
        variant = VARIANTS[plan.variant]
        private = variant.program is not None or variant.private
        program = env.spec_.make_expert(env.composer_env) if private else env.expert
        if variant.program is not None:
            variant.program(program, plan.params)
        self._run = _Run(plan, program, private, np.random.default_rng(plan.noise_seed))
        self._pushed.clear()
        env.composer_env.random_state.seed(plan.sim_seed)

    def before_step(self, env) -> None:
        run, xfrc = self._run, env.physics.data.xfrc_applied
        for body in self._pushed:
            xfrc[body, :3] = 0.0
        self._pushed.clear()
        for body, force, first, end in run.pushes:
            if first <= run.t < end:
                xfrc[body, :3] += force
                self._pushed.add(body)
        run.t += 1

    def observe(self, env, expert_action: np.ndarray) -> dict[str, torch.Tensor]:
        run = self._run
        if run.private:
            if run.t == 0:
                run.program.reset()  # after the simulator's reset
            action = run.program.act()
        else:
            action = expert_action.copy()
        if run.program.phase in GRIP_PHASES:
            run.held += 1
        code = BehaviourCode.SCRIPTED
        variant = VARIANTS[run.plan.variant]
        if variant.step is not None:
            action, code = variant.step(run, action)
        if any(start <= run.t < start + length for start, length in run.plan.pauses):
            action, code = _freeze(action), BehaviourCode.PAUSE
        self._start_pushes(env)
        pushing = any(first <= run.t < end for _, _, first, end in run.pushes)
        high = run.program.ctl.high
        action = action + run.plan.noise * high * run.rng.standard_normal(9)
        action = np.clip(action, -high, high).astype(np.float32)
        return {
            "behaviour_action": torch.from_numpy(action),
            "behaviour_code": torch.tensor([int(code)]),
            "behaviour_push": torch.tensor([pushing]),
            "behaviour_variant": torch.tensor([run.plan.variant_id]),
            "behaviour_episode": torch.tensor([run.plan.episode]),
        }

    def _start_pushes(self, env) -> None:
        """Turns the pushes planned for this step into forces on simulator bodies."""
        run, physics, task = self._run, env.physics, env.task
        for push in run.plan.pushes:
            if push.step != run.t:
                continue
            direction = np.asarray(push.direction)
            if push.target == "arm":
                body = physics.bind(task.hand.mjcf_model.find("body", "hand")).element_id
                force = push.size * direction
            else:
                props = env.spec_.props(task)
                prop = props[min(int(push.which * len(props)), len(props) - 1)]
                body = physics.bind(mjcf.get_attachment_frame(prop.mjcf_model)).element_id
                tcp = physics.data.site_xpos[env._tcp]
                if np.linalg.norm(physics.data.xpos[body] - tcp) < PROP_PUSH_CLEARANCE:
                    continue
                force = physics.model.body_subtreemass[body] * push.size * direction
            run.pushes.append((int(body), force, run.t, run.t + push.steps))


# ---------------------------------------------------------------------------- the policy
class BehaviourPolicy(TensorDictModuleBase):
    """Executes the behaviour mix: copies ``behaviour_action`` to ``action``.

    All randomness lives in the env's :class:`BehaviourMix`, so this policy is stateless
    and works unchanged in multi-process collectors.

    """

    in_keys = ["behaviour_action"]
    out_keys = ["action"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        if "behaviour_action" not in tensordict.keys():
            raise KeyError(
                "BehaviourPolicy needs the 'behaviour_action' key: build the env with "
                "make_env(..., behaviour=BehaviourMix(...))."
            )
        tensordict.set("action", tensordict.get("behaviour_action").clone())
        return tensordict
