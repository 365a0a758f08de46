"""Mutation fuzzing of the input surfaces (docs/robustness.md, Fuzzing): ``.graph`` files, config values,
``env.step`` actions, the batched env, the TorchRL env and the command line.  Every case ends in
exactly one class:

``accepted``   the input was taken and an independent oracle found it well-formed
``own``        the package's own error type (MapError, ConfigError, UnknownOptionError,
               ActionError, InputError, StudyError, ArgumentError; on the command line also an
               argparse usage error or a ValueError raised by the project's own code, which
               the CLI prints as one line) -- the wanted outcome for bad input
``foreign``    any other exception (a bug: counted with its type and a sample message)
``hang``       the case did not finish within ``--timeout`` seconds (SIGALRM; a batch of
               B > 64 envs gets B / 64 times that: building one env takes about 25 ms)
``coerced``    the input was taken although the oracle says it is malformed (a bug)
``partial``    a rejected call changed the object it was called on (a bug)

Batch: make_batch arguments (num_envs, max_robots, copy, autoreset_mode, maps) from a hostile
pool, reset seeds, options and masks on a live batch, and steps of a batch whose maps callable
sometimes draws an entry too large for the padding or no entry at all.  TorchRL:
PatrolTorchRLEnv's episode_metrics, autoreset_mode, copy, num_envs, max_robots and set_seed; an
accepted env resets and takes 3 steps.  CLI: ``run`` with hostile ``--seed``/``--set`` and
``study --dry-run`` with hostile ``--seeds``, ``--param``, ``--set``, ``--grid`` and study
files; a dry run that says valid is followed by its first job, which must end "done".

Maps: random mutations (token replaced by a hostile token, deleted, duplicated, swapped, digits
changed, Unicode whitespace, truncation, huge counts, ...) of the real patrolling_sim maps; an
accepted map also runs 20 env steps.  Config: 1-3 fields set to values from a pool of valid,
boundary and hostile values (wrong types, strings and mappings for sequences, bools for numbers,
tiny and huge magnitudes, inf/nan, 400-digit ints); an accepted config runs up to 30 steps.
Actions: a dict of hostile or valid actions per step (unknown keys, missing keys, non-integers,
numpy scalars and 0-d arrays, out-of-range ints) in both ``invalid_action`` modes; a rejected
step must leave the state unchanged and a retry with valid actions must work.

    python benchmarks/fuzz.py [--cases 10000] [--surface all|maps|config|actions|batch|torchrl|cli]
                              [--maps-dir DIR] [--timeout 5] [--seed 0]
"""

from __future__ import annotations

import argparse
import collections
import copy
import math
import os
import re
import signal
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

import patrol_env
from agents.model_files import ModelError
from patrol_env.cliargs import ArgumentError
from patrol_env.config import _FLAGS, PRESET_FIELDS, ConfigError, PatrolConfig, UnknownOptionError
from patrol_env.env import ActionError
from patrol_env.maps import PACKAGED_MAP_DIR, MapError, builtin_map, load_graph
from patrol_env.study.spec import StudyError
from patrol_env.validate import MAX_NUM_ENVS, InputError

OWN = (MapError, ConfigError, UnknownOptionError, ActionError, InputError, StudyError, ModelError)
# (CliRefused, the CLI's one-line refusal, joins OWN below its definition)
DEFAULT_MAPS = PACKAGED_MAP_DIR


class Hang(Exception):
    """Raised by the alarm when a case runs past its time limit."""


class Partial(Exception):
    """A rejected call that changed the object it was called on."""


def _alarm(signum, frame):
    raise Hang()


class Tally:
    def __init__(self, surface: str) -> None:
        self.surface = surface
        self.counts = collections.Counter()
        self.samples: dict[str, list[str]] = collections.defaultdict(list)

    def add(self, kind: str, note: str = "") -> None:
        self.counts[kind] += 1
        if kind in BAD and len(self.samples[kind]) < 5:
            self.samples[kind].append(note[:300])

    def line(self) -> str:
        c = self.counts
        return (
            f"{self.surface:8s} cases {sum(c.values()):6d}  accepted {c['accepted']:6d}  "
            f"own-type errors {c['own']:6d}  foreign-type crashes {c['foreign']:3d}  "
            f"hangs {c['hang']:3d}  silent coercions {c['coerced']:3d}  "
            f"partial effects {c['partial']:3d}"
        )


#: the outcomes that are bugs
BAD = ("foreign", "hang", "coerced", "partial")


def run_case(tally: Tally, timeout: float, fn) -> None:
    """Run one case under the alarm and classify it (``fn`` returns None or a coercion note)."""
    signal.setitimer(signal.ITIMER_REAL, getattr(fn, "timeout", timeout))
    try:
        note = fn()
    except Hang:
        tally.add("hang", repr(getattr(fn, "desc", "")))
        return
    except Partial as exc:
        tally.add("partial", f"{exc} <- {getattr(fn, 'desc', '')!r}")
        return
    except OWN:
        tally.add("own")
        return
    except Exception as exc:  # noqa: BLE001 - the point is to count them
        tally.add("foreign", f"{type(exc).__name__}: {exc} <- {getattr(fn, 'desc', '')!r}")
        return
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
    if note:
        tally.add("coerced", f"{note} <- {getattr(fn, 'desc', '')!r}")
    else:
        tally.add("accepted")


def random_steps(env, rng: np.random.Generator, steps: int) -> None:
    """Reset and take up to ``steps`` steps with random valid actions."""
    obs, infos = env.reset(seed=int(rng.integers(1 << 30)))
    for _ in range(steps):
        if not env.agents:
            break
        acts = {a: int(rng.choice(np.flatnonzero(o["action_mask"]))) for a, o in obs.items()}
        obs, _, _, _, infos = env.step(acts)


# ---- maps ------------------------------------------------------------------------------------
HOSTILE_TOKENS = [
    "-1",
    "0",
    "-0",
    "+5",
    "1e308",
    "1e-320",
    "4.9e-324",
    "nan",
    "inf",
    "-inf",
    "1_0",
    "١٢",
    "１２",
    "12.0",
    "3.5",
    "4294967295",
    "4294967296",
    "9" * 400,
    "abc",
    "0x10",
    "1e5",
    "99999999",
    "2147483648",
    ".5",
    "5.",
    "1e",
    "--3",
    "\u00a012",
    "12\u2003",
    "0.0001",
    "1e-5",
    "1e10",
    "0b11",
    "१",
    "½",
    "1,5",
    "NaN",
    "Infinity",
    "1e400",
    "-1e308",
    "\x00",
    "3\u20094",
]
UNICODE_WS = ["\u00a0", "\u2003", "\u2009", "\u3000", "\u0085", "\u2028", "\x1c", "\x1f"]
ASCII_WS = re.compile(r"[ \t\n\v\f\r]+")
UINT = re.compile(r"[0-9]+")
REAL = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")


def mutate(text: str, rng: np.random.Generator) -> str:
    """One to three random mutations of a ``.graph`` text."""
    for _ in range(int(rng.integers(1, 4))):
        toks = [t for t in ASCII_WS.split(text) if t]
        if not toks:
            return text
        i = int(rng.integers(len(toks)))
        op = int(rng.integers(10))
        if op == 0:
            toks[i] = HOSTILE_TOKENS[int(rng.integers(len(HOSTILE_TOKENS)))]
        elif op == 1:
            del toks[i]
        elif op == 2:
            toks.insert(i, toks[i])
        elif op == 3:
            j = int(rng.integers(len(toks)))
            toks[i], toks[j] = toks[j], toks[i]
        elif op == 4:  # change one character to a random digit or symbol
            t = toks[i]
            k = int(rng.integers(len(t)))
            toks[i] = t[:k] + "0123456789.-+eE_"[int(rng.integers(16))] + t[k + 1 :]
        elif op == 5:  # glue two tokens with Unicode whitespace
            if i + 1 < len(toks):
                toks[i : i + 2] = [
                    toks[i] + UNICODE_WS[int(rng.integers(len(UNICODE_WS)))] + toks[i + 1]
                ]
        elif op == 6:  # huge or off-by-one vertex count
            toks[0] = str(
                rng.choice(
                    [int(toks[0]) + 1 if toks[0].isdigit() else 3, 10**9, 4294967295, 10**12, 2]
                )
            )
        elif op == 7:  # scale a number by a power of ten
            if REAL.fullmatch(toks[i]):
                toks[i] = repr(
                    float(
                        f"{toks[i]}e{int(rng.integers(-320, 310))}"
                        if "e" not in toks[i].lower()
                        else toks[i]
                    )
                )
        elif op == 8:  # truncate
            toks = toks[:i]
        else:
            toks[i] = toks[i] + "x" if rng.random() < 0.5 else "-" + toks[i]
        text = " ".join(toks) + "\n"
    return text


def graph_oracle(text: str, g) -> str | None:
    """Independent check of an accepted file: every numeric token in the strict grammar (ASCII
    digits; unsigned integers where the reference reads %u) and the values read back."""
    toks = [t for t in ASCII_WS.split(text) if t]
    if len(toks) < 6:
        return "accepted a file with fewer than 6 tokens"
    for k in (0, 1, 2):
        if not UINT.fullmatch(toks[k]):
            return f"header token {k} {toks[k]!r} is not an unsigned integer"
    for k in (3, 4, 5):
        if not REAL.fullmatch(toks[k]):
            return f"header token {k} {toks[k]!r} is not a decimal number"
    if int(toks[0]) != g.n_vertices:
        return f"N {toks[0]} != {g.n_vertices} vertices"
    i = 6
    pos_px = g.meta["pos_px"]
    for b in range(g.n_vertices):
        vid, x, y, k = toks[i : i + 4]
        if not (
            UINT.fullmatch(vid) and UINT.fullmatch(k) and REAL.fullmatch(x) and REAL.fullmatch(y)
        ):
            return f"vertex {b}: malformed block head {toks[i : i + 4]}"
        if (float(x), float(y)) != tuple(pos_px[b]):
            return f"vertex {b}: position {x} {y} read as {tuple(pos_px[b])}"
        i += 4
        for _ in range(int(k)):
            w, _d, c = toks[i : i + 3]
            if not (UINT.fullmatch(w) and REAL.fullmatch(c)):
                return f"vertex {b}: malformed neighbour triple {toks[i : i + 3]}"
            if not (float(c) > 0 and math.isfinite(float(c))):
                return f"vertex {b}: cost {c} accepted"
            i += 3
    if i != len(toks):
        return f"{len(toks) - i} trailing tokens accepted"
    return None


def fuzz_maps(n: int, rng, timeout: float, maps_dir: Path) -> Tally:
    tally = Tally("maps")
    files = sorted(maps_dir.glob("*.graph"))
    if not files:
        raise SystemExit(f"fuzz: no .graph files in {maps_dir} (use --maps-dir)")
    texts = [f.read_text() for f in files]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "case.graph"
        for _ in range(n):
            text = mutate(texts[int(rng.integers(len(texts)))], rng)
            path.write_text(text, encoding="utf-8")

            def case(text=text):
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    g = load_graph(path)
                note = graph_oracle(text, g)
                if note is None:
                    env = patrol_env.make(g, n_robots=min(2, g.n_vertices), duration=60.0)
                    random_steps(env, rng, 20)
                return note

            case.desc = text[:200]
            run_case(tally, timeout, case)
    return tally


# ---- config ----------------------------------------------------------------------------------
HOSTILE_VALUES = [
    None,
    True,
    False,
    0,
    1,
    -1,
    2,
    3,
    7,
    0.0,
    -0.0,
    0.5,
    1.0,
    1.5,
    2.5,
    5.0,
    30.0,
    1e-300,
    5e-324,
    1e-9,
    1e-4,
    1e-3,
    0.999e-3,
    1e6,
    1e9,
    1.1e9,
    1e200,
    1e308,
    float("inf"),
    float("-inf"),
    float("nan"),
    10**400,
    -(10**400),
    "",
    "0",
    "01",
    "1.0",
    "office",
    "random",
    "any",
    "neighbors",
    "keep",
    "raise",
    "idleness",
    "visit",
    "none",
    b"1",
    [0, 1],
    [0.1, 0.2],
    (0, 1, 2),
    [],
    {"a": 1},
    {0: 0.1},
    {0, 1},
    1 + 0j,
    np.int64(3),
    np.float64(0.5),
    np.bool_(True),
    np.array([0, 1]),
    np.array(2),
    np.float32("nan"),
    [0.0] * 8,
    list(range(8)),
    [0] * 8,
    [0.1] * 8,
    ["0"] * 8,
    [True] * 8,
    [float("nan")] * 8,
    "0,1,2,3,4,5,6,7",
]
SEQ_FIELDS = ("start_vertices", "anomalies", "robot_noise", "anomaly_schedule")
STR_FIELDS = (
    "map",
    "action_mode",
    "reward",
    "invalid_action",
    "fidelity",
    "interference_mode",
    "blocking",
    "obs_mode",
)
FLAG_FIELDS = _FLAGS  # every True/False option of PatrolConfig


def _same(stored, given) -> bool:
    if isinstance(given, np.ndarray):
        given = given.tolist()
    if isinstance(given, (list, tuple)):
        return (
            isinstance(stored, tuple)
            and len(stored) == len(given)
            and all(_same(s, g) for s, g in zip(stored, given))
        )
    if isinstance(given, np.generic):
        given = given.item()
    return type(stored) in (type(given), float) and stored == given


def config_oracle(cfg: PatrolConfig, kw: dict) -> str | None:
    """An accepted value must be of the field's kind and stored unchanged."""
    for k, v in kw.items():
        stored = getattr(cfg, k)
        if k in FLAG_FIELDS:
            ok = isinstance(v, (bool, np.bool_))
        elif k in STR_FIELDS:
            ok = isinstance(v, str) or (v is None and k in PRESET_FIELDS)
        elif k in SEQ_FIELDS:
            ok = (
                v is None
                or (k in ("anomalies", "start_vertices") and isinstance(v, str) and v == "random")
                or isinstance(v, (list, tuple, np.ndarray))
            )
        else:
            ok = not isinstance(v, (bool, np.bool_, str, bytes)) and not isinstance(
                v, (list, tuple, dict, set, np.ndarray, complex)
            )
        if not ok:
            return f"{k}={v!r} accepted as {stored!r}"
        if not (v is None or isinstance(v, str) or _same(stored, v)):
            return f"{k}={v!r} stored as {stored!r}"
    return None


def fuzz_config(n: int, rng, timeout: float) -> Tally:
    tally = Tally("config")
    graph = builtin_map("office")
    names = [f.name for f in PatrolConfig.__dataclass_fields__.values()]
    for _ in range(n):
        kw = {}
        for _ in range(int(rng.integers(1, 4))):
            name = names[int(rng.integers(len(names)))]
            if rng.random() < 0.02:
                name = name + "_typo"
            if rng.random() < 0.5:
                kw[name] = HOSTILE_VALUES[int(rng.integers(len(HOSTILE_VALUES)))]
            else:  # a magnitude from 1e-6 to 1e11, either side of the documented bounds
                x = float(10.0 ** rng.uniform(-6, 11))
                kw[name] = x if rng.random() < 0.8 else int(x)
        n_robots = int(rng.integers(1, 9))

        def case(kw=kw, n_robots=n_robots):
            cfg = PatrolConfig(n_robots=n_robots).replace(**kw)  # the path make() takes
            env = patrol_env.make(graph, config=cfg)
            note = config_oracle(env.config, kw)
            if note is None:
                random_steps(env, rng, 30)
            return note

        case.desc = {
            k: (v if not isinstance(v, int) or abs(v) < 10**20 else "<huge int>")
            for k, v in kw.items()
        }
        run_case(tally, timeout, case)
    return tally


# ---- actions ---------------------------------------------------------------------------------
HOSTILE_ACTIONS = [
    2.7,
    3.0,
    "3",
    "",
    True,
    False,
    b"1",
    None,
    float("inf"),
    float("nan"),
    [1],
    (1,),
    1 + 0j,
    -1,
    40,
    10**20,
    10**400,
    np.float64(1.0),
    np.bool_(True),
    np.array([1]),
    np.array(1.5),
    np.array("1"),
    {"v": 1},
    object(),
    np.uint8(1),
    np.int8(-1),
    np.array(3, dtype=np.int16),
]


def snapshot(env) -> tuple:
    sim = env.unwrapped.sim
    return (
        sim.now,
        tuple(sim.vertex),
        tuple(sim.goal),
        tuple(sim.pending),
        sim.invalid_actions,
        tuple(sim.depart),
        tuple(sim.arrival),
    )


def fuzz_actions(n: int, rng, timeout: float) -> Tally:
    tally = Tally("actions")
    envs = [
        patrol_env.make("office", n_robots=4, duration=600.0),
        patrol_env.make(
            "office", n_robots=4, duration=600.0, invalid_action="keep", action_mode="any"
        ),
    ]
    for _ in range(n):
        env = envs[int(rng.integers(2))]
        if not env.agents or rng.random() < 0.05:
            env.reset(seed=int(rng.integers(1 << 30)))
        base = env.unwrapped
        deciding = list(base.sim.pending)
        valid = {
            f"robot_{i}": int(rng.choice(np.flatnonzero(base.action_mask(i))))
            for i in range(base.config.world.n_robots)
        }
        acts: object = dict(valid)
        r = rng.random()
        if r < 0.7:
            who = (
                f"robot_{deciding[int(rng.integers(len(deciding)))]}"
                if deciding and rng.random() < 0.8
                else f"robot_{int(rng.integers(4))}"
            )
            acts[who] = (
                HOSTILE_ACTIONS[int(rng.integers(len(HOSTILE_ACTIONS)))]
                if rng.random() < 0.7
                else int(rng.integers(-2, 42))
            )
        elif r < 0.8:
            acts[["robot_9", "robot-0", 0, "ROBOT_0", None][int(rng.integers(5))]] = 1
        elif r < 0.9 and deciding:
            del acts[f"robot_{deciding[0]}"]
        elif r < 0.95:
            acts = [list(valid.values()), "robot_0", None, 3][int(rng.integers(4))]

        def case(env=env, acts=acts, valid=valid, base=base):
            before = snapshot(env)
            inv0 = env.unwrapped.sim.invalid_actions
            pend = set(env.unwrapped.sim.pending)
            try:
                env.step(acts)
            except OWN:
                if snapshot(env) != before:
                    raise RuntimeError("a rejected step changed the state") from None
                env.step(valid)  # the retry with valid actions works
                raise
            for a, x in acts.items():  # accepted: every action was an integer
                if not (
                    isinstance(x, (int, np.integer))
                    and not isinstance(x, (bool, np.bool_))
                    or isinstance(x, np.ndarray)
                    and x.ndim == 0
                    and x.dtype.kind in "iu"
                ):
                    return f"{a}={x!r} accepted"
            expected = 0  # invalid integers of deciding robots ("keep" mode replaces them)
            for a, x in acts.items():
                i = int(a.split("_")[1])
                v, x = before[1][i], int(x)
                if i in pend and not (0 <= x < base.n_vertices and base._choice[v, x]):
                    expected += 1
            counted = base.sim.invalid_actions - inv0
            if counted != expected:
                return f"{counted} invalid actions counted, {expected} expected"
            return None

        case.desc = acts
        run_case(tally, timeout, case)
    return tally


# ---- the batched env -------------------------------------------------------------------------
#: values for make_batch's own arguments and reset's seed, options and mask
BATCH_VALUES = [
    *HOSTILE_VALUES,
    np.int64(2),
    np.int64(-1),
    np.uint8(3),
    np.float64(2.0),
    1024,
    1025,
    10**6,
    "same_step",
    "disabled",
    "ring",
    "nomap",
    ("ring", 2),
    ("ring", 2.0),
    ("ring", "2"),
    ("ring",),
    ("ring", 2, 3),
    [("ring", 2)],
    [("ring", 0)],
    [("ring", 9)],
    ["ring", "office"],
    ["ring", ("office", 3)],
    {"office": 3},
    [None],
    [5],
    np.array([1, 0]),
    np.array([True, False]),
    np.array([1.0, 0.0]),
    [2, 0],
    [1, 0.5],
    ["a", ""],
    [True, False],
    [[True, False]],
    "10",
]
BATCH_ARGS = ("num_envs", "max_robots", "copy", "autoreset_mode", "maps")


def batch_snapshot(benv) -> tuple:
    """What a rejected reset or step must leave as it was."""
    return (
        benv._base_seed,
        tuple(benv._episode.tolist()),
        tuple(benv._done.tolist()),
        benv._token,
        tuple((s.sim.now, tuple(s.sim.vertex), tuple(s.sim.goal)) for s in benv._slots),
        benv._state.tobytes(),
        benv._mask.tobytes(),
    )


def _is_int(x) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))


def _rejected(obj, snap, call) -> None:
    """Run ``call``; an own-type error must leave ``obj`` as ``snap`` (else Partial)."""
    before = snap(obj)
    try:
        call()
    except OWN:
        if snap(obj) != before:
            raise Partial("a rejected call changed the env") from None
        raise


class SampledMaps:
    """A maps callable: office with 2 or 3 robots, sometimes an entry too large for the
    padding (4 robots) or not a map entry at all."""

    def __init__(self, rng, bad: float) -> None:
        self.rng, self.bad = rng, bad

    def __call__(self, draw):
        n = int(draw.integers(2, 4))
        if self.rng.random() < self.bad:
            return [("office", 4), 5, ("office", "3"), None, {"office": 2}][
                int(self.rng.integers(5))
            ]
        return ("office", n)


def _batch_construct(kw: dict) -> str | None:
    n = kw.get("num_envs", 2)
    benv = patrol_env.make_batch(
        "office", n, duration=300.0, **{k: v for k, v in kw.items() if k != "num_envs"}
    )
    if not (_is_int(n) and benv.num_envs == n):
        return f"num_envs={n!r} taken as {benv.num_envs}"
    if kw.get("max_robots") is not None and not (
        _is_int(kw["max_robots"]) and benv.N == kw["max_robots"]
    ):
        return f"max_robots={kw['max_robots']!r} taken as {benv.N}"
    if "copy" in kw and not isinstance(kw["copy"], (bool, np.bool_)):
        return f"copy={kw['copy']!r} accepted"
    maps = kw.get("maps")
    if isinstance(maps, str) and any(s.env.graph.name != maps for s in benv._slots):
        return f"maps={maps!r} not read as one map"
    benv.reset(seed=0)
    acts = benv._mask.argmax(-1)
    benv.step(acts)
    return None


def _batch_reset(benv, seed, options) -> str | None:
    _rejected(benv, batch_snapshot, lambda: benv.reset(seed=seed, options=options))
    if seed is not None and not (_is_int(seed) and seed >= 0 and benv._base_seed == seed):
        return f"seed={seed!r} taken as {benv._base_seed}"
    mask = (options or {}).get("reset_mask") if isinstance(options, dict) else None
    if mask is not None:
        arr = np.asarray(mask)
        if not (arr.dtype == np.bool_ or arr.dtype.kind in "iu" and np.isin(arr, (0, 1)).all()):
            return f"reset_mask={mask!r} accepted"
    return None


def fuzz_batch(n: int, rng, timeout: float) -> Tally:
    """make_batch arguments, reset seeds/options/masks and steps of a sampled-maps batch; a
    rejected reset or step must change nothing."""
    tally = Tally("batch")
    V = patrol_env.make("office").n_vertices

    def fresh_sampled():
        return patrol_env.make_batch(
            "office",
            3,
            maps=SampledMaps(rng, 0.02),
            max_robots=3,
            max_vertices=V,
            duration=float(rng.choice([20.0, 300.0])),
        )

    plain = patrol_env.make_batch("office", 3, duration=300.0, autoreset_mode="disabled")
    plain.reset(seed=1)
    sampled, drop = None, []
    for _ in range(n):
        r = rng.random()
        pick = lambda: BATCH_VALUES[int(rng.integers(len(BATCH_VALUES)))]  # noqa: E731
        if r < 0.35:
            kw = {
                BATCH_ARGS[int(i)]: pick()
                for i in rng.choice(len(BATCH_ARGS), int(rng.integers(1, 3)), replace=False)
            }

            def case(kw=kw):
                return _batch_construct(kw)

            case.desc = kw
            n_envs = kw.get("num_envs", 2)
            if _is_int(n_envs) and 64 < n_envs <= MAX_NUM_ENVS:  # time linear in B
                case.timeout = timeout * n_envs / 64
        elif r < 0.7:
            seed = pick() if rng.random() < 0.6 else None
            options = pick() if rng.random() < 0.3 else None
            if rng.random() < 0.4:
                options = {"reset_mask": pick()}

            def case(seed=seed, options=options):
                return _batch_reset(plain, seed, options)

            case.desc = {"seed": seed, "options": options}
        else:
            if sampled is None or rng.random() < 0.05:
                try:
                    sampled = fresh_sampled()
                    sampled.reset(seed=int(rng.integers(1 << 30)))
                except OWN:  # the first draws were bad entries
                    sampled = None
                    continue

            def case(benv=sampled):
                acts = benv._mask.argmax(-1)
                try:
                    _rejected(benv, batch_snapshot, lambda: benv.step(acts))
                except OWN:
                    drop.append(True)  # its next map is bad: every step is refused
                    raise
                return None

            case.desc = "step of a sampled-maps batch"
        run_case(tally, timeout, case)
        if drop:
            sampled, drop[:] = None, []
    return tally


# ---- the TorchRL env -------------------------------------------------------------------------
METRIC_VALUES = [
    None,
    "time_avg_idleness",
    "time_avg_idlness",
    "avg_idleness",
    ("avg_idleness", "worst_idleness"),
    ["f_score", "f_score"],
    ("quorum",),
    ("false_alarm_rate",),
    "",
    "x",
    5,
    [1],
    (None,),
    b"avg_idleness",
    {"avg_idleness": 1},
    {"avg_idleness"},
    ("AVG_IDLENESS",),
]


def fuzz_torchrl(n: int, rng, timeout: float) -> Tally:
    """PatrolTorchRLEnv constructor arguments (episode_metrics, autoreset_mode, copy,
    num_envs, max_robots) and set_seed; an accepted env runs a short rollout whose episode
    entries are the names given."""
    tally = Tally("torchrl")
    import torch

    from patrol_env.integrations.torchrl import PatrolTorchRLEnv
    from patrol_env.sim.registry import METRICS

    pick = lambda pool: pool[int(rng.integers(len(pool)))]  # noqa: E731
    for _ in range(n):
        kw = {"episode_metrics": pick(METRIC_VALUES)}
        for name in ("autoreset_mode", "copy", "num_envs", "max_robots"):
            if rng.random() < 0.1:
                kw[name] = pick(BATCH_VALUES)
        seed = pick(BATCH_VALUES) if rng.random() < 0.25 else 0

        def case(kw=kw, seed=seed):
            n_envs = kw.pop("num_envs", 2)
            env = PatrolTorchRLEnv("office", n_envs, duration=30.0, **kw)
            given = kw.get("episode_metrics")
            names = (given,) if isinstance(given, str) else tuple(given or ())
            if env.episode_metrics != names or any(m not in METRICS for m in names):
                return f"episode_metrics={given!r} taken as {env.episode_metrics}"
            env.set_seed(seed)
            if not (seed is None or _is_int(seed) and seed >= 0):
                return f"set_seed({seed!r}) accepted"
            td = env.reset()
            for _ in range(3):
                mask = td["robot", "action_mask"]
                td["robot", "action"] = torch.argmax(mask.int(), dim=-1)
                td = env.step(td)["next"]
            for m in names:
                if ("episode", m) not in td.keys(True):
                    return f"episode metric {m!r} missing"
            return None

        case.desc = {**kw, "seed": seed}
        n_envs = kw.get("num_envs", 2)
        if _is_int(n_envs) and 64 < n_envs <= MAX_NUM_ENVS:  # time linear in B
            case.timeout = timeout * n_envs / 64
        run_case(tally, timeout, case)
    return tally


# ---- the command line ------------------------------------------------------------------------
CLI_VALUES = [
    "0",
    "1",
    "-1",
    "2.7",
    "abc",
    "",
    "nan",
    "inf",
    "1e400",
    "99999999999",
    "0-99999999999",
    "3-1",
    "1,1",
    "1,2",
    "true",
    "none",
    "10**6",
    "0x10",
    "1_0",
    "office",
    "any",
    "yield",
    "30,0,12",
    "1,a",
    " ",
    "\u00a0",
    "٣",
]
CLI_FIELDS = [
    "noise",
    "n_robots",
    "comm_range",
    "action_mode",
    "blocking",
    "narrow_passages",
    "obs_mode",
    "fidelity",
    "start_vertices",
    "nosuchfield",
    "map",
    "invalid_action",
]
TOML_VALUES = [
    "5",
    '"x"',
    "[1, 2]",
    "{a = 1}",
    "-1",
    "1.5",
    "true",
    "[]",
    "99999999999",
    '["RAND"]',
    '["RAND", "NOPE"]',
    '{map = "office"}',
    "{noise = [0, 0.1]}",
    "{none = {}}",
    "{a = {noise = 0.1}}",
    "{RAND = {x = 1}}",
    "[0.5]",
    '"office"',
    "{duration = 30}",
]
TOML_KEYS = [
    "name",
    "algorithms",
    "seeds",
    "grid",
    "config",
    "params",
    "trajectory_seeds",
    "conditions",
    "study",
    "nosuchkey",
]


def _cli(argv: list[str]) -> int:
    """Parse ``argv`` and run the subcommand in this process, as ``patrol-env`` does but with
    the exception itself raised (the CLI prints an own-type error as one line, exit code 2):
    an argparse usage error is :class:`CliRefused`."""
    import contextlib
    import io

    from patrol_env.cli import build_parser

    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            args = build_parser().parse_args(argv)
        except SystemExit as e:
            if e.code == 2:
                raise CliRefused(err.getvalue()) from None
            raise
        return int(args.func(args) or 0)


PROJECT_DIRS = tuple(
    str(Path(patrol_env.__file__).resolve().parents[1] / d) for d in ("patrol_env", "baselines")
)


def _raised_by_project(exc: BaseException) -> bool:
    """Whether the innermost frame of ``exc`` is the project's code (a ``raise`` with its own
    message), not numpy's, json's or the standard library's."""
    tb = exc.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    return tb is not None and tb.tb_frame.f_code.co_filename.startswith(PROJECT_DIRS)


class CliRefused(Exception):
    """The CLI refused the input with one line (exit code 2)."""


OWN = (*OWN, CliRefused, ArgumentError)


def fuzz_cli(n: int, rng, timeout: float) -> Tally:
    """``run`` with hostile --set/--seed, ``study --dry-run`` with hostile --seeds, --param,
    --set, --grid and study files.  Exit 2 with one error line and no traceback is the own
    outcome; a dry run that says valid must be followed by a first run that is done."""
    tally = Tally("cli")
    import baselines
    from patrol_env.cli import build_parser
    from patrol_env.study.cli import spec_from_args
    from patrol_env.study.runner import run_job

    algs = ["RAND", "CR", "SEBS", "GBS", "DTAG", "CBLS", "nope", "rand"]
    tmp = Path(tempfile.mkdtemp(prefix="fuzz-cli-"))
    pick = lambda pool: pool[int(rng.integers(len(pool)))]  # noqa: E731
    for i in range(n):
        r = rng.random()
        alg = pick(algs)
        if r < 0.3:
            argv = ["run", "--alg", alg, "--duration", "20"]
            if rng.random() < 0.5:
                argv += ["--seed", pick(CLI_VALUES)]
            for _ in range(int(rng.integers(0, 3))):
                argv += ["--set", f"{pick(CLI_FIELDS)}={pick(CLI_VALUES)}"]
        else:
            argv = ["study", "--dry-run", "--alg", alg, "--duration", "20"]
            if rng.random() < 0.5:
                argv += ["--seeds", pick(CLI_VALUES)]
            if rng.random() < 0.5:
                cls = baselines.policy_class(alg) if alg.upper() in baselines.registered() else None
                names = sorted(getattr(cls, "defaults", {})) + ["nosuch"]
                argv += ["--param", f"{alg}.{pick(names)}={pick(CLI_VALUES)}"]
            if rng.random() < 0.3:
                argv += ["--set", f"{pick(CLI_FIELDS)}={pick(CLI_VALUES)}"]
            if rng.random() < 0.2:
                argv += ["--grid", f"{pick(CLI_FIELDS)}={pick(CLI_VALUES)},{pick(CLI_VALUES)}"]
            if rng.random() < 0.3:
                f = tmp / f"s{i}.toml"
                lines = [f"{pick(TOML_KEYS)} = {pick(TOML_VALUES)}" for _ in range(3)]
                f.write_text("\n".join(dict.fromkeys(lines)) + "\n")
                argv += ["--config", str(f)]

        def case(argv=argv):
            try:
                rc = _cli(argv)
            except (ValueError, FileNotFoundError) as exc:
                if not _raised_by_project(exc):
                    raise
                raise CliRefused(str(exc)) from None  # printed as one line, exit code 2
            if rc != 0:
                raise RuntimeError(f"exit {rc}")
            if argv[0] == "study":  # valid at dry run: the first run must not fail
                args = build_parser().parse_args(argv)
                job = spec_from_args(args).jobs()[0]
                res = run_job(job)
                if res["status"] != "done":
                    return "dry run valid, first run failed: " + res["error"].strip()[-90:]
            return None

        case.desc = argv
        run_case(tally, timeout, case)
    return tally


# ---- saved models --------------------------------------------------------------------------
MODEL_DIR = Path(__file__).resolve().parent.parent / "examples" / "models" / "graph_ros"
#: env_config.json fields the saved-models surface sets to hostile values (() is the whole file)
MODEL_FIELDS = (
    (),
    ("policy",),
    ("algorithm",),
    ("view",),
    ("view", "robot_id"),
    ("view", "maps"),
    ("ppo",),
    ("ppo", "policy_kwargs"),
    ("ppo", "policy_kwargs", "features_extractor_kwargs"),
    ("ppo", "policy_kwargs", "features_extractor_kwargs", "hidden"),
    ("ppo", "policy_kwargs", "features_extractor_kwargs", "rounds"),
    ("ppo", "policy_kwargs", "net_arch"),
    ("ppo", "policy_kwargs", "activation_fn"),
    ("patrol_config",),
    ("patrol_config", "map"),
    ("patrol_config", "n_robots"),
    ("patrol_config", "max_vertices"),
    ("patrol_config", "obs_mode"),
    ("patrol_config", "obs_visit_stats"),
    ("patrol_config", "action_mode"),
    ("patrol_config", "idleness_scale"),
    ("patrol_config", "start_vertices"),
)
MODEL_VALUES = (
    None,
    True,
    0,
    1,
    -1,
    8,
    40,
    10**20,
    1.5,
    float("nan"),
    float("inf"),
    "",
    "graph",
    "mlp",
    "flat",
    "office",
    "no_such_map",
    "ReLU",
    "os.system",
    "\x00",
    [],
    [1, 2],
    [1],
    [[1]],
    {},
    {"a": 1},
    {":serialized:": "gAR9lC4="},
    "MAPPO",
    [16, 16],
)


def _mutate_model(d: Path, rng: np.random.Generator) -> str:
    """Damage the model folder ``d`` one random way; returns what was done."""
    import json
    import zipfile

    meta_path, zpath = d / "env_config.json", d / "model.zip"
    kind = int(rng.integers(0, 6))
    if kind <= 1:  # 1-3 hostile field values, maybe the text cut
        meta = json.loads(meta_path.read_text())
        done = []
        for _ in range(int(rng.integers(1, 4))):
            path = MODEL_FIELDS[int(rng.integers(len(MODEL_FIELDS)))]
            value = copy.deepcopy(MODEL_VALUES[int(rng.integers(len(MODEL_VALUES)))])
            done.append(f"{'.'.join(path) or '<file>'}={value!r}")
            if not path:
                meta = value
                continue
            node = meta
            for k in path[:-1]:
                node = node.get(k) if isinstance(node, dict) else None
            if isinstance(node, dict):
                node[path[-1]] = value
        text = json.dumps(meta)
        if kind == 1:
            text = text[: int(rng.integers(0, len(text) + 1))]
            done.append(f"cut to {len(text)}")
        meta_path.write_text(text)
        return "env_config " + ", ".join(done)
    if kind == 2:  # a file gone
        victim = meta_path if rng.random() < 0.5 else zpath
        victim.unlink()
        return f"{victim.name} removed"
    if kind == 3:  # the archive's bytes cut or flipped
        raw = bytearray(zpath.read_bytes())
        at = int(rng.integers(0, len(raw)))
        if rng.random() < 0.5:
            raw = raw[:at]
        else:
            raw[at] ^= int(rng.integers(1, 256))
        zpath.write_bytes(bytes(raw))
        return f"model.zip bytes damaged at {at}"
    with zipfile.ZipFile(zpath) as z:  # a member dropped, cut, flipped or replaced
        members = {n: z.read(n) for n in z.namelist()}
    name = ("data", "policy.pth")[int(rng.integers(2))]
    how = ("drop", "cut", "flip", "json")[int(rng.integers(4))]
    blob = bytearray(members[name])
    if how == "drop":
        del members[name]
    elif how == "cut":
        members[name] = bytes(blob[: int(rng.integers(0, len(blob)))])
    elif how == "flip":
        blob[int(rng.integers(len(blob)))] ^= int(rng.integers(1, 256))
        members[name] = bytes(blob)
    else:
        members[name] = json.dumps(MODEL_VALUES[int(rng.integers(len(MODEL_VALUES)))]).encode()
    with zipfile.ZipFile(zpath, "w") as z:
        for n, b in members.items():
            z.writestr(n, b)
    return f"model.zip member {name}: {how}"


def fuzz_models(n: int, rng, timeout: float) -> Tally:
    """Saved models: a copy of a shipped model folder damaged one way per case (hostile
    env_config.json values, truncated JSON, missing files, a damaged archive or member) is
    loaded through the policy registry (``ppo:DIR``) and, when accepted, runs 20 env steps.
    Own type: ``agents.ModelError`` (one line naming a file of the folder; anything else is
    counted as foreign).  Oracle for an accepted case: the config's ``view.robot_id`` is a real
    bool and the policy's action mode and robot_id are the file's values, unchanged."""
    import json
    import shutil

    from patrol_env.policies import resolve_policy

    resolve_policy(f"ppo:{MODEL_DIR}")  # imports torch and SB3 outside the cases' time limit
    tally = Tally("models")
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(n):
            d = Path(tmp) / f"m{k}"
            shutil.copytree(MODEL_DIR, d)
            desc = _mutate_model(d, rng)

            def case(d=d):
                try:
                    pol = resolve_policy(f"ppo:{d}")
                except ModelError as exc:
                    msg = str(exc)
                    if "\n" in msg or str(d) not in msg:
                        raise RuntimeError(
                            f"ModelError not one line naming the folder: {msg}"
                        ) from None
                    raise
                meta = json.loads((d / "env_config.json").read_text())
                view = meta.get("view", {})
                if type(view.get("robot_id", False)) is not bool:
                    return f"robot_id {view.get('robot_id')!r} accepted"
                if pol.robot_id != view.get("robot_id", False):
                    return "robot_id changed"
                if pol.action_mode != meta["patrol_config"].get("action_mode", "neighbors"):
                    return "action_mode changed"
                env = patrol_env.make("office", n_robots=3, duration=60.0, **pol.env_options)
                env.reset(seed=0)
                obs, infos = env.reset(seed=0)
                pol.reset(env, seed=0)
                for _ in range(20):
                    if not env.agents:
                        break
                    obs, _, _, _, infos = env.step(pol.act(obs, infos))
                return None

            case.desc = desc
            run_case(tally, timeout, case)
            shutil.rmtree(d, ignore_errors=True)
    return tally


#: surface name -> fuzzer (maps takes the maps folder too)
SURFACES = {
    "maps": fuzz_maps,
    "config": fuzz_config,
    "actions": fuzz_actions,
    "batch": fuzz_batch,
    "torchrl": fuzz_torchrl,
    "cli": fuzz_cli,
    "models": fuzz_models,
}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=10000, help="cases per surface")
    ap.add_argument("--surface", default="all", choices=("all", *SURFACES))
    ap.add_argument(
        "--maps-dir",
        type=Path,
        default=Path(os.environ.get("PATROL_ENV_MAPS", "").split(os.pathsep)[0] or DEFAULT_MAPS),
    )
    ap.add_argument("--timeout", type=float, default=5.0, help="seconds per case")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    signal.signal(signal.SIGALRM, _alarm)
    rng = np.random.default_rng(args.seed)
    surfaces = tuple(SURFACES) if args.surface == "all" else (args.surface,)
    failures = 0
    for s in surfaces:
        t0 = time.perf_counter()
        if s == "maps":
            tally = fuzz_maps(args.cases, rng, args.timeout, args.maps_dir)
        else:
            tally = SURFACES[s](args.cases, rng, args.timeout)
        print(f"{tally.line()}  ({time.perf_counter() - t0:.0f} s)", flush=True)
        for kind, notes in tally.samples.items():
            for note in notes:
                print(f"    {kind}: {note}")
        failures += sum(tally.counts[k] for k in BAD)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
