"""World profiles (``hecg.envs.world``): reading, checking and writing them back; a malformed
profile is one line naming the file, the key and what was expected, through the real
``hecg run`` and ``hecg bench``; a session recorded in the realistic world replays."""

from __future__ import annotations

import re
from importlib import resources
from pathlib import Path

import pytest

from hecg.envs.world import (
    IDEAL,
    SCHEMA,
    WorldProfile,
    load_world,
    packaged_worlds,
    resolve_world,
)
from hecg.exceptions import ConfigError
from hecg.io.safeio import LIMITS
from tests.hecg.cli_helpers import REPO, hecg, one_error_line

REALISTIC_TOML = Path(str(resources.files("hecg") / "data" / "worlds" / "realistic.toml"))


class Step:
    """A reference program's action (what :meth:`WorldProfile.budget_s` reads)."""

    def __init__(self, name: str):
        self.name = name


# -- malformed profiles through the real command ---------------------------------------------
def _write(folder: Path, name: str, body: str | bytes | None) -> Path:
    f = folder / name
    if body is None:
        return f                      # left missing
    if body == "folder":
        f.mkdir()
    elif isinstance(body, bytes):
        f.write_bytes(body)
    else:
        f.write_text(body)
    return f


BIG = "# " + "x" * LIMITS["profile"] + "\n"

#: (case, file body, what the error line must say besides the file's name)
MALFORMED = [
    ("syntax", "[lasting\nstuck = 0.1\n", ["not valid TOML", "line 1"]),
    ("section", "[lastin]\nstuck = 0.1\n", ["unknown section 'lastin'",
                                            "(did you mean 'lasting'?)"]),
    ("key", "[lasting]\nstukc = 0.1\n", ["unknown key 'lasting.stukc'",
                                         "(did you mean 'lasting.stuck'?)"]),
    ("action-case", "[durations]\nwalk = 3\n", ["unknown key 'durations.walk'",
                                                "(did you mean 'durations.WALK'?)"]),
    ("probability", "[faults]\ngrasp_slip = 1.5\n", [
        "key 'faults.grasp_slip' must be a probability in [0, 1], got 1.5"]),
    ("negative-probability", "[observability]\nstale_reading = -0.1\n", [
        "key 'observability.stale_reading' must be a probability in [0, 1], got -0.1"]),
    ("nan", "[faults]\ntimeout = nan\n", [
        "key 'faults.timeout' must be a probability in [0, 1], got nan"]),
    ("negative-duration", "[durations]\nWALK = -3\n", [
        "key 'durations.WALK' must be a number at least 0, got -3"]),
    ("infinite-duration", "[budget]\nfixed_s = inf\n", [
        "key 'budget.fixed_s' must be a number at least 0, got inf"]),
    ("string-for-number", "[budget]\nslack = \"two\"\n", [
        "key 'budget.slack' must be a number at least 0, got 'two'"]),
    ("bool-for-number", "[lasting]\nstuck = true\n", [
        "key 'lasting.stuck' must be a probability in [0, 1], got true"]),
    ("string-for-names", "[consequences]\nfragile = \"cup\"\n", [
        "key 'consequences.fragile' must be a list of names (strings), got 'cup'"]),
    ("number-in-names", "[consequences]\nfragile = [\"cup\", 3]\n", [
        "key 'consequences.fragile' must be a list of names (strings), got ['cup', 3]"]),
    ("number-for-text", "[world]\nname = 3\n", ["key 'world.name' must be a string, got 3"]),
    ("section-not-a-table", "faults = 0.1\n", ["'faults' must be a table of keys"]),
    ("likelihoods-name", "[emc]\nlikelihoods = \"realistc\"\n", [
        "key 'emc.likelihoods' must be a likelihood table (realistic or a .tsv file), "
        "got 'realistc'"]),
    ("likelihoods-file", "[emc]\nlikelihoods = \"no/such.tsv\"\n", [
        "key 'emc.likelihoods' must be a likelihood table", "got 'no/such.tsv' (no such file)"]),
    ("missing", None, ["no such file"]),
    ("folder", "folder", ["is a folder, not a file"]),
    ("binary", bytes(range(256)) * 8, ["not UTF-8 text"]),
    ("enormous", BIG, ["too large for a profile file", f"at most {LIMITS['profile']:,}"]),
]


@pytest.mark.parametrize("command", ["run", "bench"])
@pytest.mark.parametrize("case, body, expected", MALFORMED, ids=[m[0] for m in MALFORMED])
def test_a_malformed_profile_is_one_line_naming_file_key_and_expectation(
        tmp_path, command, case, body, expected):
    f = _write(tmp_path, f"{case}.toml", body)
    if command == "run":
        p = hecg("run", "--task", "27_2", "--world", f, "--no-session", "-q", cwd=tmp_path)
    else:
        p = hecg("bench", "--tasks", REPO / "benchmarks" / "dev_tasks.txt", "--limit", "1",
                 "--variants", "full", "--world", f, "--json", tmp_path / "out.json",
                 "--results", tmp_path / "rows.jsonl", cwd=tmp_path)
    line = one_error_line(p)            # non-zero, one line, no traceback
    assert p.returncode == 2            # a ConfigError: a usage error
    assert line.startswith(f"hecg: error: world profile {f}: "), line
    for piece in expected:
        assert piece in line, line
    for nothing in ("out.json", "rows.jsonl", "sessions"):     # refused before any episode
        assert not (tmp_path / nothing).exists(), nothing


def test_an_unknown_world_name_is_one_line(tmp_path):
    line = one_error_line(hecg("run", "--task", "27_2", "--world", "realistc", "--no-session",
                               cwd=tmp_path))
    assert line == ("hecg: error: unknown world 'realistc': choose ideal, "
                    f"{', '.join(packaged_worlds())} or a .toml file")


# -- a realistic session replays --------------------------------------------------------------
def _record(tmp_path: Path, world: str | Path, seed: int) -> tuple[Path, str]:
    """Run ``hecg run 27_2 --world WORLD --seed SEED``: the session file and the output."""
    sessions = tmp_path / f"sessions-{Path(str(world)).stem}-{seed}"
    p = hecg("run", "--task", "27_2", "--world", world, "--seed", seed, "--sessions",
             sessions, "-q", cwd=tmp_path, timeout=300)
    assert p.returncode in (0, 1), p.stderr     # the episode may fail; it must be recorded
    assert "Traceback" not in p.stderr and p.stderr == ""
    (session,) = sessions.glob("*.jsonl")
    return session, p.stdout


def _replays(tmp_path: Path, session: Path) -> None:
    r = hecg("replay", session, "--check", "-q", cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "every decision and state hash matches" in r.stdout and "Traceback" not in r.stderr


@pytest.mark.parametrize("seed", [3, 0, 7])
def test_a_realistic_session_replays_with_check(tmp_path, seed):
    from hecg.records.session import read_session

    session, _ = _record(tmp_path, "realistic", seed)
    header = read_session(session).header
    assert header["world"] == resolve_world("realistic").to_json()
    _replays(tmp_path, session)


def test_a_session_ended_by_its_budget_replays_with_check(tmp_path):
    from hecg.records.session import read_session

    f = tmp_path / "hurried.toml"
    f.write_text("[budget]\nslack = 0.5\n[durations]\ndefault = 5.0\n[faults]\ntimeout = 0.3\n")
    session, out = _record(tmp_path, f, 1)
    # named after its file; half the gold program's nominal time cannot reach the goals
    assert "world hurried: ended by budget" in out
    assert read_session(session).header["world"]["world"]["name"] == "hurried"
    _replays(tmp_path, session)


# -- hecg.envs.world ------------------------------------------------------------------------------
def test_json_round_trip():
    for w in (IDEAL, resolve_world("realistic"),
              WorldProfile.from_json({"lasting": {"stuck": 0.25},
                                      "durations": {"WALK": 2, "default": 1.5}})):
        back = WorldProfile.from_json(w.to_json())
        assert back == w and back.to_json() == w.to_json()
        assert back.name == w.name and back.ideal == w.ideal
    # every section complete, names as lists in JSON
    j = resolve_world("realistic").to_json()
    assert set(j) == set(SCHEMA)
    assert isinstance(j["consequences"]["fragile"], list)


def test_dump_toml_round_trip(tmp_path):
    odd = WorldProfile.from_json({"world": {"name": "odd", "description": 'a "quoted" \\ one'},
                                  "consequences": {"fragile": ["cup", "wine glass"]},
                                  "durations": {"WALK": 2.5}})
    for w in (IDEAL, resolve_world("realistic"), odd):
        f = tmp_path / f"{w.name}.toml"
        f.write_text(w.dump_toml())
        back = load_world(f)
        assert back == w and back.to_json() == w.to_json(), w.name
        assert back.source == str(f)
    assert load_world(tmp_path / "odd.toml").world.description == 'a "quoted" \\ one'


def _another(kind: str, value):
    """A value of ``kind`` other than ``value``."""
    if kind == "p":
        return 0.5 if value != 0.5 else 0.25
    if kind == "seconds":
        return value + 1.0
    return ["thing"] if kind == "names" else "realistic"   # text: emc.likelihoods


def test_ideal_property():
    assert IDEAL.ideal and IDEAL.name == "ideal"
    assert WorldProfile.from_json({}).ideal
    # the name and description are not mechanisms
    assert WorldProfile.from_json({"world": {"name": "calm", "description": "x"}}).ideal
    for section, keys in SCHEMA.items():
        if section == "world":
            continue
        for key, (kind, value) in keys.items():
            other = _another(kind, value)
            w = WorldProfile.from_json({section: {key: other}})
            assert not w.ideal, f"{section}.{key}"
    assert not WorldProfile.from_json({"durations": {"WALK": 1.0}}).ideal  # a new action
    assert not resolve_world("realistic").ideal


def test_duration_and_budget():
    w = WorldProfile.from_json({"durations": {"default": 2.0, "WALK": 10.0},
                                "budget": {"fixed_s": 30.0, "slack": 1.5}})
    assert w.duration("WALK") == 10.0 and w.duration("GRAB") == 2.0
    program = [Step("WALK"), Step("GRAB"), Step("WALK")]
    assert w.budget_s(program) == pytest.approx(30.0 + 1.5 * 22.0)
    assert w.budget_s([]) == 30.0
    assert IDEAL.budget_s(program) is None and IDEAL.duration("WALK") == 1.0
    assert WorldProfile.from_json({"budget": {"fixed_s": 30.0}}).budget_s(program) is None
    real = resolve_world("realistic")
    assert real.duration("WALK") == 15.0 and real.duration("NO_SUCH") == 5.0
    assert real.budget_s([Step("WALK")]) == pytest.approx(60.0 + 2.0 * 15.0)


def test_resolve_world(tmp_path):
    assert resolve_world(None) is IDEAL and resolve_world("ideal") is IDEAL
    real = resolve_world("realistic")
    assert real.name == "realistic" and real.source == "realistic"
    assert resolve_world(real) is real
    assert resolve_world(real.to_json()) == real
    assert resolve_world(str(REALISTIC_TOML)) == real
    assert resolve_world(REALISTIC_TOML) == real
    f = tmp_path / "sticky.toml"
    f.write_text("[lasting]\nstuck = 0.5\n")
    w = resolve_world(str(f))
    assert w.lasting.stuck == 0.5 and w.lasting.misplaced == 0.0 and w.source == str(f)
    assert w.name == "sticky"          # named after its file, never "ideal"
    g = tmp_path / "profile.txt"       # a file that is not .toml is read as a profile too
    g.write_text("[world]\nname = \"plain\"\n[faults]\ntimeout = 0.1\n")
    assert resolve_world(str(g)).name == "plain"
    assert resolve_world(str(g)).fault_rates() == {"timeout": 0.1}
    with pytest.raises(ConfigError, match=r"^world profile .*nope\.toml: no such file$"):
        resolve_world(str(tmp_path / "nope.toml"))
    with pytest.raises(ConfigError, match=r"^unknown world 'nope': choose ideal, realistic"):
        resolve_world("nope")
    with pytest.raises(ConfigError, match=r"^world must be a name, a \.toml file or a profile, "
                                          r"not int$"):
        resolve_world(3)
    with pytest.raises(ConfigError, match=r"^world profile \(session header\): must be a table"):
        WorldProfile.from_json(["x"], where="(session header)")
    with pytest.raises(ConfigError, match=r"\(session header\): unknown section 'wrold'"):
        resolve_world({"wrold": {}})


def test_an_empty_profile_file_is_the_ideal_world(tmp_path):
    f = tmp_path / "empty.toml"
    f.write_text("# nothing\n")
    w = load_world(f)
    assert w.ideal and w == IDEAL and w.name == "ideal"


def test_attribute_errors_name_the_section_and_key():
    w = resolve_world("realistic")
    with pytest.raises(AttributeError, match="section 'lasting' has no key 'nope'"):
        w.lasting.nope  # noqa: B018
    with pytest.raises(AttributeError):
        w.nosection  # noqa: B018


# -- the shipped realistic profile -----------------------------------------------------------
KEY = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\s*=")


def test_the_realistic_profile_loads_and_every_key_is_documented():
    assert "realistic" in packaged_worlds()
    w = load_world(REALISTIC_TOML)
    assert w.name == "realistic" and not w.ideal
    lines = REALISTIC_TOML.read_text().splitlines()
    section, seen, undocumented = None, set(), []
    for k, line in enumerate(lines):
        if line.startswith("["):
            section = line.strip("[] ")
            continue
        m = KEY.match(line)
        if not m:
            continue
        seen.add((section, m.group(1)))
        if section == "world":           # the profile's own name and description
            continue
        # up over the keys documented together (and a long list's continuation lines) to
        # the comment above them
        j = k - 1
        while j >= 0 and (KEY.match(lines[j]) or lines[j].startswith(" ")):
            j -= 1
        if j < 0 or not lines[j].startswith("#"):
            undocumented.append(f"{section}.{m.group(1)} (line {k + 1})")
    assert not undocumented, undocumented
    # every key of the file is a value of the profile, as written
    for section, key in seen:
        assert key in w.values[section], (section, key)
    assert {s for s, _ in seen} == set(SCHEMA)
    # no key is written twice (TOML refuses it, and the comments would disagree)
    assert len(seen) == sum(1 for ln in lines if KEY.match(ln))
