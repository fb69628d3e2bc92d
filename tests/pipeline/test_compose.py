"""Every combination of the Hydra groups composes and validates for srl-pipeline; run
folders name the choices; bad methods and stages fail before any compute."""

from __future__ import annotations

import importlib.util
import itertools

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.hydra_config import HydraConfig
from hydra.errors import ConfigCompositionException

from srl.config import validate
from srl.pipeline import METHODS, STAGES, job_methods
from srl.pipeline.run import compose_method, method_overrides
from tests.pipeline.conftest import CONF, make

COMPARE = ["gt", "bc", "tgr_i", "sup_and_flat"]  # what reward=compare runs


def options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF / group).glob("*.yaml"))


@pytest.fixture(scope="module")
def hydra_ctx():
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        yield


def test_the_groups_of_the_design_have_their_options():
    assert options("experiment") == sorted([
        "quickstart", "fig3_episode_level", "fig3_paper_crr", "fig4_timestep_level",
        "fig5_reward_vs_return",
        "fig6_tgr_i_iterations", "supp_crr_vs_d4pg", "supp_budgets", "beyond_refinement",
        "beyond_active", "beyond_active_gt", "beyond_mixed", "beyond_mixed_gt",
    ])  # fmt: skip
    assert options("reward") == sorted(["compare", *(m for m in METHODS if m != "bc")])
    assert options("agent") == ["bc", "crr", "crr_mc", "d4pg"]
    assert options("scale") == ["cpu", "paper", "quick", "tiny"]
    assert set(options("hydra/launcher")) == {"parallel", "slurm", "ray_cluster", "ray_local"}


# Every (reward, agent, supervision), with obs and scale rotated through all their options
# (task x obs x scale: tests/test_config.py).
OBS, SCALES = options("obs"), options("scale")
COMBOS = [
    (reward, agent, supervision, OBS[i % len(OBS)], SCALES[i % len(SCALES)])
    for i, (reward, agent, supervision) in enumerate(
        itertools.product(options("reward"), options("agent"), options("supervision"))
    )
]


@pytest.mark.parametrize("reward, agent, supervision, obs, scale", COMBOS)
def test_every_combination_composes_and_every_method_validates(
    hydra_ctx, reward, agent, supervision, obs, scale
):
    overrides = [f"reward={reward}", f"agent={agent}", f"supervision={supervision}",
                 f"obs={obs}", f"scale={scale}"]  # fmt: skip
    if obs == "embedding":  # names its encoder (a reward run's file) and emits pixels
        overrides.append("obs.encoder=reward_model.pt")
    cfg = compose("pipeline", overrides=overrides)
    objects = validate(cfg)
    assert objects["reward"].method == ("tgr_i" if reward == "compare" else reward)
    assert objects["agent"].name == agent
    assert objects["pipeline"].selected == list(STAGES)
    settings = objects["pipeline"]
    methods = job_methods(settings.methods, objects["reward"].method, agent)
    if agent == "bc":
        assert methods == ["bc"]
    else:
        assert methods == (COMPARE if reward == "compare" else [reward])
    method_cfg = compose_method(cfg, overrides, methods[0], config_name="pipeline")
    checked = validate(method_cfg)
    assert checked["scale"].name == scale
    assert checked["obs"].env == ("pixels" if obs == "embedding" else obs)
    if methods[0] in ("sup_demo", "sup_and_flat"):  # mixed supervision has step labels too
        kind = "mixed" if supervision == "mixed" else "timestep"
        assert checked["supervision"].kind == kind
    if methods[0] == "bc":
        assert checked["agent"].name == "bc" and not checked["agent"].reads_reward


@pytest.mark.parametrize("task", options("task"))
@pytest.mark.parametrize("experiment", options("experiment"))
def test_every_experiment_composes_on_every_task(hydra_ctx, task, experiment):
    cfg = compose("pipeline", overrides=[f"experiment={experiment}", f"task={task}"])
    objects = validate(cfg)
    assert objects["task"].name == task
    if experiment == "quickstart":
        assert objects["scale"].name == "quick" and objects["supervision"].budget == 8
        assert objects["pipeline"].methods == ["gt", "bc", "tgr_i", "sup_and_flat"]
    else:  # a paper figure: its sweep is in the config, for `srl-pipeline -m experiment=...`
        assert objects["scale"].name == "paper" and cfg.data.seed == 0
        assert "seed" in cfg_hydra(experiment).sweeper.params


@pytest.mark.parametrize("experiment", options("experiment"))
def test_every_experiment_names_its_agent_and_why(hydra_ctx, experiment):
    lines = (CONF / "experiment" / f"{experiment}.yaml").read_text().splitlines()
    (line,) = [line for line in lines if line.strip().startswith("- override /agent:")]
    choice, _, why = line.split(":", 1)[1].partition("#")
    # the CRR that learns on this data; fig3_paper_crr is the paper's CRR beside it
    expected = "crr" if experiment == "fig3_paper_crr" else "crr_mc"
    assert choice.strip() == expected and why.strip()
    cfg = compose("pipeline", overrides=[f"experiment={experiment}"])
    assert validate(cfg)["agent"].name == expected
    if experiment == "supp_crr_vs_d4pg":  # its sweep compares the agents
        assert cfg_hydra(experiment).sweeper.params.agent == "crr_mc,d4pg"


def cfg_hydra(experiment):
    return compose(
        "pipeline", overrides=[f"experiment={experiment}"], return_hydra_config=True
    ).hydra


@pytest.mark.parametrize("launcher", options("hydra/launcher"))
def test_every_launcher_config_composes(hydra_ctx, launcher):
    plugin = {"parallel": "hydra_plugins.hydra_joblib_launcher",
              "slurm": "hydra_plugins.hydra_submitit_launcher",
              "ray_cluster": "hydra_plugins.hydra_ray_launcher",
              "ray_local": "hydra_plugins.hydra_ray_launcher"}[launcher]  # fmt: skip
    if importlib.util.find_spec(plugin) is None:
        pytest.skip(f"{plugin} is not installed")
    hydra = compose(
        "pipeline", overrides=[f"hydra/launcher={launcher}"], return_hydra_config=True
    ).hydra
    assert "Launcher" in hydra.launcher._target_


def run_dir(overrides, *, multirun=False) -> str:
    """What Hydra names the run (or sweep job) folder, resolved as Hydra resolves it."""
    cfg = compose("pipeline", overrides=overrides, return_hydra_config=True)
    excluded = cfg.hydra.job.config.override_dirname.exclude_keys
    cfg.hydra.job.override_dirname = ",".join(
        o for o in overrides if o.split("=")[0] not in excluded
    )
    cfg.hydra.job.name = "pipeline"  # what Hydra names the job of srl/cli/pipeline.py
    HydraConfig.instance().set_config(cfg)
    return cfg.hydra.sweep.subdir if multirun else cfg.hydra.run.dir


def test_run_folders_name_the_choices_methods_budget_and_seed(hydra_ctx):
    assert run_dir([]) == (
        "runs/pipeline/task=lift,obs=features,method=gt+bc+tgr_i+sup_and_flat,agent=crr_mc,"
        "supervision=episode,budget=8,scale=quick,seed=0"
    )
    assert run_dir(["reward=oril", "seed=2", "supervision.budget=4"], multirun=True) == (
        "task=lift,obs=features,method=oril,agent=crr_mc,supervision=episode,budget=4,"
        "scale=quick,seed=2"
    )
    assert run_dir(["agent=bc"], multirun=True).startswith(
        "task=lift,obs=features,method=bc,agent=bc"
    )
    # sup_* run on timestep labels, and the folder says so; other overrides are appended
    assert run_dir(["reward=sup_and_flat", "reward.lr=0.001"], multirun=True) == (
        "task=lift,obs=features,method=sup_and_flat,agent=crr_mc,supervision=timestep,budget=8,"
        "scale=quick,seed=0,reward.lr=0.001"
    )
    # a path is one folder name, not nested folders
    assert run_dir(["train.dataset=data/a%b"], multirun=True).endswith(
        ",seed=0,train.dataset=data%2Fa%25b"
    )
    long = [f"agent.model.hidden_dims=[{','.join(['512'] * 30)}]"]
    assert run_dir(long, multirun=True).endswith(
        ",seed=0,overrides=" + run_dir(long, multirun=True)[-10:]
    )
    assert len(run_dir(long, multirun=True)) < 160


def test_method_overrides_replace_the_reward_agent_and_supervision():
    cfg = make(["reward=tgr_i", "seed=3"])
    assert method_overrides(cfg, ["reward=tgr_i", "seed=3"], "tgr_i") is None
    assert method_overrides(cfg, ["reward=tgr_i", "seed=3"], "gt") == ["seed=3", "reward=gt"]
    assert method_overrides(cfg, ["reward=tgr_i"], "bc") == ["reward=tgr_i", "agent=bc"]
    assert method_overrides(cfg, ["+supervision=episode"], "sup_demo") == [
        "reward=sup_demo", "supervision=timestep",
    ]  # fmt: skip


@pytest.mark.parametrize(
    "override, match",
    [
        (
            "pipeline.methods=[gt,crr_gt]",
            r"pipeline.methods: 'crr_gt' is not allowed; choose from: gt, bc",
        ),
        (
            "pipeline.stages=[generate,learn]",
            r"pipeline.stages: 'learn' is not allowed; choose from: generate",
        ),
        ("pipeline.skip=[eval]", r"pipeline.skip: 'eval' is not allowed"),
        ("pipeline.methods=[gt,gt]", r"pipeline.methods lists a name twice"),
        ("pipeline.methods=[]", r"pipeline.methods is empty"),
        (
            "pipeline.skip=[generate,annotate,reward,relabel,train,evaluate,report]",
            "leaves no stage",
        ),
    ],
)
def test_bad_methods_and_stages_name_the_key(override, match):
    with pytest.raises(ValueError, match=match):
        validate(make([override]))


def test_a_wrong_type_fails_at_composition():
    with pytest.raises(ConfigCompositionException, match="stages"):
        make(["pipeline.stages=7"])


def test_agent_bc_runs_bc_only():
    assert job_methods(["gt", "bc"], "tgr_i", "bc") == ["bc"]
    assert job_methods(None, "tgr_i", "bc") == ["bc"]
    cfg = make(["agent=bc"])  # the quickstart's comparison, with agent=bc: the BC baseline
    settings = validate(cfg)["pipeline"]
    assert job_methods(settings.methods, "tgr_i", "bc") == ["bc"]


def test_choosing_a_reward_replaces_the_comparison_and_keeps_reward_overrides():
    cfg = make(["reward=oril", "reward.lr=0.001"])
    settings = validate(cfg)["pipeline"]
    assert settings.methods is None and cfg.reward.lr == 0.001
    assert job_methods(settings.methods, "oril", "crr") == ["oril"]
    cfg = make(["reward.t0=40"])  # the comparison: its reward node takes reward.* overrides
    assert validate(cfg)["pipeline"].methods == COMPARE and cfg.reward.t0 == 40
