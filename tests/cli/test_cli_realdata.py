"""The analysis commands on real-data shapes (issue 13), in-process through ``bayeslag.cli.main``.

Profile warnings in ``limits`` text and JSON (an empty-bin tabulated template), ``--profile-out``
(the library's profile, refusing to overwrite), source names matched through card aliases (the
H.E.S.S. DL3 ``OBJECT`` 'PKS 2155-304'), several files forming one source (``--events`` given
several times before one ``--source``, or a glob), the ``--ra/--dec`` source position for CSV
files, and the README's source-card example. The DL3 tests skip when the data are absent.
"""

from __future__ import annotations

import glob
import json
import re
from pathlib import Path

import numpy as np
import pytest

from bayeslag.cli import main

from conftest import GRB, REPO_ROOT, simulated_batch, simulated_events

EMPTY_BIN_CARD = """name = "emptybin"
redshift = 0.5
num_events = 21
[window]
t_min = 0.0
t_max = 100.0
e_min = 0.1
e_max = 1.0
[signal.template]
kind = "tabulated"
edges = [0.0, 40.0, 60.0, 100.0]
heights = [1.0, 0.0, 1.0]
[signal.spectrum]
kind = "power_law"
index = 2.0
"""


def run(capsys, *argv):
    rc = main(list(map(str, argv)))
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.fixture
def empty_bin(tmp_path):
    """A tabulated card with an empty bin [40, 60] s and events (CSV) of which one 1-TeV event
    lies in it: −2 ln L = +inf at λ = 0 and on part of the scan."""
    from bayeslag.events import EventList, write_events

    card = tmp_path / "emptybin.toml"
    card.write_text(EMPTY_BIN_CARD)
    rng = np.random.default_rng(1)
    t = np.concatenate([rng.uniform(8, 32, 10), rng.uniform(68, 92, 10), [50.0]])
    e = np.concatenate([rng.uniform(0.1, 0.12, 20), [1.0]])
    events = write_events(EventList(t, e), tmp_path / "emptybin.csv")
    return card, events


def test_limits_warns_in_text_and_json_on_an_infinite_profile(capsys, empty_bin):
    card, events = empty_bin
    args = ["limits", "--events", events, "--source", card, "--model", "JP"]
    rc, out, _ = run(capsys, *args, "--json")
    assert rc == 0
    doc = json.loads(out)
    assert doc["infinite_at_zero"] is True
    assert doc["infinite_on_scan"] and 0 < doc["infinite_fraction"] < 1
    assert any(n.startswith("WARNING: −2 ln L is +inf/NaN") for n in doc["notes"])
    assert any("NOT a detection" in n for n in doc["notes"])
    rc, text, _ = run(capsys, *args)
    assert rc == 0
    assert re.search(r"^  WARNING: −2 ln L is \+inf/NaN on \d+ of 65 scan points", text, re.M)
    assert re.search(r"^  WARNING: −2 ln L\(λ = 0\) = \+inf", text, re.M)


def test_limits_refuses_a_profile_infinite_everywhere(capsys, tmp_path, empty_bin):
    from bayeslag.events import EventList, write_events

    card, _ = empty_bin
    events = write_events(EventList([50.0, 5.0, 95.0], [0.1, 1.0, 1.0]), tmp_path / "imp.csv")
    rc, out, err = run(capsys, "limits", "--events", events, "--source", card, "--model", "JP")
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and "every one of the 65 scanned λ" in err


def test_profile_out_is_the_library_profile_and_is_not_overwritten(capsys, tmp_path,
                                                                  empty_bin):
    from bayeslag.events import read_events
    from bayeslag.frequentist import lag_limits
    from bayeslag.likelihood import event_data
    from bayeslag.sources import load_file

    card, events = empty_bin
    path = tmp_path / "profile.csv"
    args = ["limits", "--events", events, "--source", card, "--model", "JP",
            "--profile-out", path]
    rc, _, _ = run(capsys, *args, "--json")
    assert rc == 0
    src = load_file(card)
    lib = lag_limits([(event_data(read_events(events), src), src)], "JP")
    lam, values = lib.profile.arrays()
    text = path.read_text()
    assert "# model: JP" in text and "# sources: emptybin" in text and "# order: 1" in text
    header = next(ln for ln in text.splitlines() if not ln.startswith("#"))
    assert header == "lambda [s/TeV^1],neg2logL,delta_neg2logL"
    table = np.loadtxt(path, delimiter=",", comments="#", skiprows=1 + text.count("#"))
    np.testing.assert_array_equal(table[:, 0], lam)
    np.testing.assert_array_equal(table[:, 1], values)
    np.testing.assert_array_equal(table[:, 2], values - lib.neg2logL_min)
    assert np.isinf(table[:, 1]).any()
    before = path.read_bytes()
    rc, _, err = run(capsys, *args)
    assert rc == 2 and "--profile-out" in err and "exists" in err
    assert path.read_bytes() == before
    rc, _, _ = run(capsys, *args, "--overwrite")
    assert rc == 0


def test_card_matches_names_titles_and_aliases():
    from bayeslag._internal.registry import card_matches, normalise_name
    from bayeslag.sources import load

    pks = load("pks2155_hess2006")
    assert normalise_name("PKS 2155-304") == normalise_name("pks2155_304") == "pks2155304"
    for name in ("PKS 2155-304", "PKS2155-304", "pks 2155 304", "pks2155_hess2006",
                 "pks2155_hess2006 (simulated)"):
        assert card_matches(pks, name), name
    for name in ("Mkn 501", "PKS 2155", "", "GRB 090510"):
        assert not card_matches(pks, name), name
    assert card_matches(load("grb090510_lat"), "GRB 090510")
    assert card_matches(load("mkn501_magic2005"), "Markarian 501")
    assert card_matches(load("grb190114c_magic"), "GRB 190114C")
    # an alias is also a name for --source
    assert load("PKS 2155-304").name == "pks2155_hess2006"


def test_another_source_name_is_still_refused(capsys, tmp_path):
    from dataclasses import replace

    from bayeslag.events import write_events

    lst = simulated_batch(GRB, 3, 34.6).event_list(0)
    path = write_events(replace(lst, meta=replace(lst.meta, source="Mkn 501")),
                        tmp_path / "other.csv")
    rc, _, err = run(capsys, "limits", "--events", path, "--source", GRB, "--model", "JP")
    assert rc == 2 and "events of source 'Mkn 501'" in err and "cannot be analysed" in err


def test_dl3_object_matches_the_builtin_card_through_its_alias(capsys, hess_dir):
    """The DL3 OBJECT 'PKS 2155-304' is no longer refused by name: the run is refused because
    its times (mission seconds) lie outside the card's window, which is expected."""
    run_file = sorted(hess_dir.glob("*.fits.gz"))[0]
    rc, _, err = run(capsys, "limits", "--events", run_file, "--source", "pks2155_hess2006",
                     "--model", "JP")
    assert rc == 2
    assert "cannot be analysed" not in err
    assert "outside the window of source 'pks2155_hess2006'" in err


def _dl3_card(tmp_path, lists):
    """A card whose window holds every event of ``lists`` (one wide pulse, alias the OBJECT)."""
    t = np.concatenate([x.time for x in lists])
    e = np.concatenate([x.energy for x in lists])
    t0, t1 = float(np.floor(t.min()) - 1), float(np.ceil(t.max()) + 1)
    card = tmp_path / "pks_runs.toml"
    card.write_text(f"""name = "pks_runs"
aliases = ["{lists[0].meta.source}"]
redshift = 0.116
num_events = {len(t)}
[window]
t_min = {t0!r}
t_max = {t1!r}
e_min = {float(e.min()) * 0.99!r}
e_max = {float(e.max()) * 1.01!r}
[signal.template]
kind = "gaussians"
means = [{0.5 * (t0 + t1)!r}]
sigmas = [{t1 - t0!r}]
amplitudes = [1.0]
[signal.spectrum]
kind = "power_law"
index = 2.5
""")
    return card


@pytest.mark.slow  # ~4 s: two real DL3 runs; test_dl3_build reads all 15
def test_two_dl3_runs_form_one_source(capsys, tmp_path, hess_dir):
    from bayeslag.events import read_events

    runs = sorted(hess_dir.glob("*.fits.gz"))[:2]
    lists = [read_events(r) for r in runs]
    card = _dl3_card(tmp_path, lists)
    expected = sum(x.num_events for x in lists)
    rc, out, err = run(capsys, "limits", "--events", runs[0], "--events", runs[1],
                       "--source", card, "--model", "JP", "--json")
    assert rc == 0, err
    assert json.loads(out)["num_events"] == expected
    # the same runs as one quoted glob pattern
    pattern = str(hess_dir / (runs[0].name[:-len("7.fits.gz")] + "[78].fits.gz"))
    assert sorted(Path(p) for p in glob.glob(pattern)) == runs
    rc, out2, err = run(capsys, "limits", "--events", pattern, "--source", card, "--model", "JP",
                        "--json")
    assert rc == 0, err
    assert json.loads(out2) == json.loads(out)


def test_groups_of_events_and_their_errors(capsys, tmp_path):
    from bayeslag.cli._common import CLIError, event_groups
    from bayeslag.cli.main import build_parser

    def groups(*argv):
        return event_groups(build_parser().parse_args(["limits", "--model", "JP", *argv]))

    assert groups("--events", "a", "--events", "b", "--source", "S", "--events", "c",
                  "--source", "T") == [(["a", "b"], "S"), (["c"], "T")]
    # equal counts pair one to one, in order, whatever the interleaving (the old form)
    assert groups("--source", "S", "--source", "T", "--events", "a", "--events", "b") == \
        [(["a"], "S"), (["b"], "T")]
    with pytest.raises(CLIError, match="no --source after it"):
        groups("--events", "a", "--events", "b", "--source", "S", "--events", "c",
               "--events", "d")
    with pytest.raises(CLIError, match="--source T: no --events before it"):
        groups("--events", "a", "--events", "b", "--source", "S", "--source", "T",
               "--source", "U")
    pattern = str(tmp_path / "nothing-*.fits")
    rc, _, err = run(capsys, "limits", "--events", pattern, "--source", GRB, "--model", "JP")
    assert rc == 2 and err.count("\n") == 1
    assert f"--events {pattern!r}: no file matches this pattern" in err


def _csv_args(*argv):
    from bayeslag.cli.main import build_parser

    return build_parser().parse_args(["limits", "--model", "JP", *map(str, argv)])


def test_csv_files_of_one_source_are_concatenated_and_checked(capsys, tmp_path):
    from dataclasses import replace

    from bayeslag.cli._common import CLIError, read_event_group
    from bayeslag.events import write_events

    lst = simulated_batch(GRB, 3, 34.6).event_list(0)
    n = len(lst)
    a = write_events(lst._take(np.arange(n // 2)), tmp_path / "a.csv")
    b = write_events(lst._take(np.arange(n // 2, n)), tmp_path / "b.csv")
    rc, out, err = run(capsys, "limits", "--events", a, "--events", b, "--source", GRB,
                       "--model", "JP", "--json")
    assert rc == 0, err
    rc, whole, _ = run(capsys, "limits", "--events", write_events(lst, tmp_path / "all.csv"),
                       "--source", GRB, "--model", "JP", "--json")
    assert json.loads(out) == json.loads(whole)
    shifted = write_events(replace(lst, meta=replace(lst.meta, mjdref=51910.0)),
                           tmp_path / "c.csv")
    with pytest.raises(CLIError, match=re.escape(f"{shifted}: mjdref 51910.0 differs")):
        read_event_group([str(a), str(shifted)], _csv_args("--events", a))


def test_ra_dec_set_the_source_position_of_a_csv(capsys, tmp_path):
    from bayeslag.cli._common import read_event_group
    from bayeslag.events import EventList, read_events, write_events

    path = write_events(EventList([0.7, 0.9, 1.1], [0.001, 0.002, 0.01]), tmp_path / "p.csv")
    assert read_events(path).meta.ra_obj is None
    lst = read_event_group([str(path)], _csv_args("--ra", 333.553, "--dec", -26.5975))
    assert (lst.meta.ra_obj, lst.meta.dec_obj) == (333.553, -26.5975)
    assert any("set from --ra/--dec" in n for n in lst.meta.notes)
    lib = read_events(path, source_ra=10.0, source_dec=20.0)
    assert (lib.meta.ra_obj, lib.meta.dec_obj) == (10.0, 20.0)
    rc, _, err = run(capsys, "limits", "--events", path, "--source", GRB, "--model", "JP",
                     "--ra", 10)
    assert rc == 2 and "--ra and --dec come together" in err
    rc, _, err = run(capsys, "limits", "--events", path, "--source", GRB, "--model", "JP",
                     "--ra", 400, "--dec", 0)
    assert rc == 2 and "--ra/--dec: right ascension 400.0 deg outside [0, 360)" in err
    rc, _, err = run(capsys, "limits", "--events", path, "--source", GRB, "--model", "JP",
                       "--ra", 333.553, "--dec", -26.5975, "--json")
    assert rc == 0, err


def test_fermi_csv_columns_without_units_read_with_options(data_dir):
    from bayeslag.events import read_events

    path = data_dir / "fermi-lat-grbs" / "GRB090510_LAT_photons.csv"
    if not path.is_file():
        pytest.skip(f"{path} not found")
    lst = read_events(path, time_unit="s", energy_unit="MeV", direction_unit="deg",
                      source_ra=333.553, source_dec=-26.5975)
    assert len(lst) == 24139 and lst.ra is not None
    assert lst.meta.ra_obj == 333.553


def test_scan_warnings_before_sampling(empty_bin):
    """fit and compare check the same profile before sampling: the empty-bin case warns."""
    from bayeslag.cli._common import profile_scan_warnings
    from bayeslag.events import read_events
    from bayeslag.likelihood import event_data
    from bayeslag.sources import load_file

    card, events = empty_bin
    src = load_file(card)
    pairs = [(event_data(read_events(events), src), src)]
    notes = profile_scan_warnings(pairs, ["nolag", "JP"])
    assert len(notes) == 2 and all(n.startswith("WARNING") and "card JP" in n for n in notes)
    assert profile_scan_warnings([(simulated_events(GRB, 3, 34.6), load_file(
        REPO_ROOT / "models" / "sources" / f"{GRB}.toml"))], ["JP"]) == []


def test_readme_source_card_example_loads(tmp_path):
    from bayeslag.sources import load_file

    text = (REPO_ROOT / "README.md").read_text()
    section = text.split("## Source cards (TOML format)", 1)[1].split("\n## ", 1)[0]
    block = re.search(r"```toml\n(.*?)```", section, re.S).group(1)
    path = tmp_path / "example.toml"
    path.write_text(block)
    card = load_file(path)
    assert card.name == "mygrb" and card.aliases == ("GRB 123456A",)
    assert card.template_kind == "gaussians" and len(card.backgrounds) == 1
    # every key the section's tables name for templates is one the parser knows
    for kind in ("gaussians", "asymmetric_gaussians", "power_law_decay", "tabulated",
                 "smoothed_blocks", "power_law", "power_law_cutoff"):
        assert f"`{kind}`" in section

