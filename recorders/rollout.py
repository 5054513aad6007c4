"""``miccheck rollout``: a trained policy drives the follower through the recording session; every rollout
is recorded as an episode.

    miccheck rollout RUN OUT --config RIG.json [--episodes N --seconds S ...]     the SO-101 arm
    miccheck rollout RUN OUT --sim [--sim-audio generator ...]                     the pty stand-ins (plumbing)
    miccheck rollout RUN OUT --sim TASK --episodes N --seed S                      a simulated task's rig
                                                                                   (sound-sorting, ...;
                                                                                   recorders.sim.tasks):
                                                                                   N per condition
    miccheck rollout RUN OUT --sim TASK --swap-audio ...                           the swapped-audio control:
                                                                                   each episode hears the same
                                                                                   scene under the other condition

The policy comes from the entry-point group ``miccheck.policies`` (ACT: ``miccheck_models.act.rollout:
load_action_source``), so ``recorders`` never imports a model package. A loader is called as
``load(run, n_action_steps=, temporal_ensemble=, mic=, camera_map=, threads=[, device=][, precision=])``
(``device``, ``precision`` only when ``--device``, ``--precision`` are given) and returns an action
source (``next_action(observation)``; optional ``begin_episode(plan, index)`` (the session's episode hook),
``control_rate_hz``, ``audio_rate``, ``image_size``, ``task``, ``describe()``, ``calls``, ``mean_step_ms``) or
None when ``run`` is not its kind of run. After recording, the success table of the new episodes (``miccheck_data.rollouts``) is printed.
"""
from __future__ import annotations

import sys
from importlib.metadata import entry_points

from .sim.tasks import task, task_names

POLICY_GROUP = "miccheck.policies"

def register(sub) -> None:
    """Add ``rollout`` to the ``miccheck`` parser."""
    from miccheck_data.cli_types import finite, non_negative, positive

    p = sub.add_parser("rollout", help="run a trained policy on the follower arm or a simulated rig and record it",
                       description="Record rollouts of the policy in RUN into the dataset folder OUT (created if "
                                   "missing), then print the success table of the new episodes.")
    p.add_argument("run", help="policy run folder (e.g. from `miccheck train act`)")
    p.add_argument("out", help="dataset folder for the recorded rollouts (created if missing)")
    p.add_argument("--policy", default=None, help=f"the {POLICY_GROUP} entry point to load RUN with "
                   "(default: the first that recognises it)")
    p.add_argument("--episodes", type=positive(int), default=1, help="episodes (with --sim TASK: per condition)")
    p.add_argument("--seconds", type=positive(float), default=None,
                   help="episode length (default 10; with --sim TASK the task's limit, 15 for sound-sorting)")
    p.add_argument("--rate", type=positive(float), default=None, help="control rate in Hz (default: the policy's)")
    p.add_argument("--reset-seconds", type=non_negative(float), default=1.0)
    p.add_argument("--condition", default="", help="label stored with each rollout (arm and stand-ins)")
    p.add_argument("--n-action-steps", type=positive(int), default=None,
                   help="actions executed from each chunk before predicting again (default: the run's)")
    p.add_argument("--temporal-ensemble", type=finite(float), default=None, metavar="COEFF",
                   help="ACT temporal ensembling (e.g. 0.01; below 0 the newest chunks weigh most) instead of "
                        "executing whole chunks")
    p.add_argument("--config", help="hardware rig JSON (as for `miccheck record --config`); its leader arm is not used")
    p.add_argument("--mic-name", default=None, help="microphone the policy listens to (default: the rig's first)")
    p.add_argument("--camera-map", action="append", default=[], metavar="POLICY=RIG",
                   help="feed the rig's camera RIG to the policy's camera POLICY; repeat for more")
    p.add_argument("--sim", nargs="?", const="standins", choices=("standins", *task_names()), default=None,
                   help="--sim: the pty stand-ins with a looping test video (tests the plumbing, not the policy); "
                        f"--sim TASK ({', '.join(task_names())}): that task's simulated rig (the policy's closed loop)")
    p.add_argument("--swap-audio", action="store_true",
                   help="with --sim TASK: the swapped-audio control; the microphone hears the same scene "
                        "under the other condition (labels audio_condition, audio_bin), camera and joints are the "
                        "episode's own")
    p.add_argument("--sim-audio", choices=("auto", "pulse", "generator", "none"), default="auto")
    p.add_argument("--seed", type=int, default=0, help="stand-ins' seed; --sim TASK: scene i has seed (SEED, i)")
    p.add_argument("--threads", type=positive(int), default=1, help="torch threads for inference (default 1)")
    p.add_argument("--device", default=None,
                   help="where the policy runs: cpu, cuda or cuda:N (default: the policy's choice; ACT: cuda when "
                        "present, else cpu); passed to the policy loader")
    p.add_argument("--precision", choices=("float32", "bfloat16"), default=None,
                   help="the policy's inference precision (ACT: its image backbone; bfloat16 where the CPU has "
                        "AMX/AVX512-BF16 or the GPU is Ampere or later; default float32); passed to the policy loader")
    p.add_argument("--json", action="store_true", help="print the success table as JSON (also with --quiet)")
    p.add_argument("--quiet", action="store_true", help="no status line and no text table")
    p.set_defaults(func=cmd_rollout)


def load_policy(run, *, name: str | None = None, **options):
    """The action source for ``run`` from the first ``miccheck.policies`` entry point that recognises it
    (or the one called ``name``); ``MicCheckError`` when none does."""
    from miccheck_data.errors import MicCheckError

    eps = sorted(entry_points(group=POLICY_GROUP), key=lambda e: e.name)
    names = ", ".join(e.name for e in eps) or "none installed"
    if name is not None:
        eps = [e for e in eps if e.name == name]
        if not eps:
            raise MicCheckError(None, "--policy", f"no {POLICY_GROUP} entry point {name!r} (installed: {names})")
    for ep in eps:
        source = ep.load()(run, **options)
        if source is not None:
            return source
    raise MicCheckError(run, None, f"not a policy run that an installed policy loads ({POLICY_GROUP}: {names})")


def _camera_map(items: list[str]) -> dict:
    out = {}
    for item in items:
        policy_cam, sep, rig_cam = item.partition("=")
        if not sep or not policy_cam or not rig_cam:
            raise ValueError(f"--camera-map {item!r}: expected POLICY=RIG")
        out[policy_cam] = rig_cam
    return out


def _describe(source) -> dict:
    return source.describe() if hasattr(source, "describe") else {}


def _record_sim_task(args, ds, source, rate: float) -> None:
    """The task's rig at the policy's control rate, audio rate and image size (what it was trained on)."""
    rig = {"control_rate_hz": rate}
    if getattr(source, "audio_rate", None):
        rig["audio_rate"] = int(source.audio_rate)
    if getattr(source, "image_size", None):
        rig["image_size"] = tuple(source.image_size)
    module = task(args.sim).rig()
    module.run_rollouts(ds, source, episodes_per_condition=args.episodes, seed=args.seed,
                        max_seconds=args.seconds or module.ROLLOUT_SECONDS, task=getattr(source, "task", "rollout"),
                        status=not args.quiet, swap_audio=args.swap_audio, **rig)


def _record_rig(args, ds, source, rate: float) -> list:
    from .session import EpisodePlan

    if args.sim == "standins":
        from .standins import SimulatedRig

        rig = SimulatedRig(audio=args.sim_audio, seed=args.seed)
        robot_type = "so101_sim"
    else:
        from .devices import HardwareRig, hardware_config_from, load_config

        if not args.config:
            raise ValueError("give --config FILE.json (the rig of `miccheck record --config`), --sim or --sim sound-sorting")
        config = hardware_config_from(load_config(args.config))
        config.leader_port = None  # the policy drives the follower: never open the leader arm
        rig = HardwareRig(config)
        robot_type = "so101"
    try:
        rig.start()
        rig.action_source = source  # the policy drives the follower instead of the (simulated) leader arm
        session = rig.session(ds, rate_hz=rate, task=getattr(source, "task", "rollout"), robot_type=robot_type,
                              status=not args.quiet)
        labels = {"policy": str(args.run), "object": "", "interaction": "rollout", "condition": args.condition}
        with session:
            return session.record([EpisodePlan(seconds=args.seconds or 10.0, labels=labels)
                                   for _ in range(args.episodes)], reset_seconds=args.reset_seconds)
    finally:
        rig.close()


def cmd_rollout(args) -> int:
    """Record the rollouts, then print the success table of the episodes this call added. Exit 0 when every
    planned episode was saved, 1 when one was not, 2 on bad arguments or a run no policy loads."""
    import json

    from miccheck_data import Dataset
    from miccheck_data.rollouts import format_table, success_table

    if args.swap_audio and args.sim not in task_names():
        print("miccheck: error: rollout: --swap-audio: only with --sim TASK (a twin scene needs a simulator)",
              file=sys.stderr)
        return 2
    try:
        options = dict(n_action_steps=args.n_action_steps, temporal_ensemble=args.temporal_ensemble,
                       mic=args.mic_name, camera_map=_camera_map(args.camera_map), threads=args.threads)
        if args.device is not None:  # only when given: a policy loader without the option still loads
            options["device"] = args.device
        if args.precision is not None:
            options["precision"] = args.precision
    except ValueError as exc:
        print(f"miccheck: error: rollout: {exc}", file=sys.stderr)
        return 2
    source = load_policy(args.run, name=args.policy, **options)
    rate = args.rate or getattr(source, "control_rate_hz", None) or 50.0
    ds = Dataset.create(args.out, exist_ok=True)
    before = {e["episode_id"] for e in ds.entries}
    try:
        if args.sim in task_names():
            _record_sim_task(args, ds, source, rate)
            planned = len(task(args.sim).rig().CONDITIONS) * args.episodes
        else:
            _record_rig(args, ds, source, rate)
            planned = args.episodes
    except ValueError as exc:
        print(f"miccheck: error: rollout: {exc}", file=sys.stderr)
        return 2
    ds = Dataset.open(args.out)
    new = [e["episode_id"] for e in ds.entries if e["episode_id"] not in before]
    calls = getattr(source, "calls", None)
    print(f"recorded {len(new)} rollout(s) into {args.out}"
          + (f"; the policy chose {calls} actions ({getattr(source, 'mean_step_ms', 0.0):.2f} ms each)"
             if calls is not None else ""), file=sys.stderr)
    if new and (args.json or not args.quiet):
        kw = {"bins": task(args.sim).rig().BINS} if args.sim in task_names() else {}  # the task's own bins
        table = success_table(ds, episode_ids=new, **kw)
        if args.json:
            print(json.dumps({**table, "policy": _describe(source)}, indent=1, default=str))
        else:
            print(format_table(table))
    return 0 if len(new) >= planned else 1
