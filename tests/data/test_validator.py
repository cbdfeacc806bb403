"""The plausibility validator (akhcfs_sumo.data.validate) on a corpus of broken trajectories, in every input format.

The corpus is built in tmp folders from real shipped events (the first two of data/catalogue): spliced vehicles (a
60-95 m position jump in one 0.1 s step), a one-sample speed spike, km/h speeds, feet, t in milliseconds, a UTF-8
byte-order mark (accepted), 5 rows, ';' separators, a header typo and a recorded follower state; each as a
per-event CSV, and where it makes sense as an NGSIM text file (18 whitespace columns, feet) and as a catalogue
folder. Every refusal goes through the command line (``akhcfs data events --data PATH``, which loads through
``load_data`` as every command does): exit status 2 and one stderr line naming the event and where (file row,
vehicle and frame, sample index and t); ``--split-implausible`` splits where asked. The shipped catalogue, the raw
I-80 sources and the raw US-101 slice pass.
"""

from __future__ import annotations

import dataclasses
import io
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from akhcfs_sumo.cli import main
from akhcfs_sumo.data import extract, sources, validate
from akhcfs_sumo.data.build import load_data, load_events, read_event_csv
from akhcfs_sumo.data.event import Event
from akhcfs_sumo.data.events import Catalogue, load_catalogue, save_catalogue
from akhcfs_sumo.data.ngsim import FT, NGSIM_COLUMNS
from akhcfs_sumo.errors import DataError
from akhcfs_sumo.paths import DEFAULT_CATALOGUE, DEFAULT_SHARED

NGSIM_ROOT = DEFAULT_SHARED / "data" / "ngsim"
US101 = NGSIM_ROOT / "us101_0750am_slice" / "trajectories-0750am-0805am_first2min.txt.gz"
needs_shared = pytest.mark.skipif(not (NGSIM_ROOT / sources.EMD_DIR).is_dir(), reason="dev sources absent")
SPLICE_AT = 277
"""sample where the spliced second vehicle starts (the first event has 554 samples)"""
SPIKE_AT = 300
"""sample of the one-sample speed spike"""


@pytest.fixture(scope="module")
def shipped() -> Catalogue:
    return load_catalogue(DEFAULT_CATALOGUE)


@pytest.fixture(scope="module")
def first(shipped) -> Event:
    return shipped[0]


def replaced(ev: Event, **kw) -> Event:
    return dataclasses.replace(ev, follower_gap=None, **kw)


def spliced(shipped: Catalogue, jump: float) -> Event:
    """The first SPLICE_AT samples of event 0 glued to event 1, whose x starts ``jump`` metres further."""
    a, b = shipped[0], shipped[1]
    x = np.concatenate([a.x[:SPLICE_AT], a.x[SPLICE_AT - 1] + jump + b.x])
    return replaced(a, event_id="mine:spliced", x=x, v=np.concatenate([a.v[:SPLICE_AT], b.v]),
                    a=np.concatenate([a.a[:SPLICE_AT], b.a]))


def spiked(ev: Event) -> Event:
    v = ev.v.copy()
    v[SPIKE_AT] += 25.0
    return replaced(ev, event_id="mine:spike", v=v)


def scaled(ev: Event, eid: str, *, x: float = 1.0, v: float = 1.0, a: float = 1.0) -> Event:
    return replaced(ev, event_id=eid, x=ev.x * x, v=ev.v * v, a=ev.a * a)


def event_frame(ev: Event, t_scale: float = 1.0) -> pd.DataFrame:
    t = np.arange(ev.n_samples) * ev.dt * t_scale
    return pd.DataFrame({"event_id": ev.event_id, "t": np.round(t, 6), "x": ev.x, "v": ev.v, "a": ev.a})


def write_csv(path: Path, df: pd.DataFrame, *, sep: str = ",", bom: bool = False) -> str:
    path.write_text(("\ufeff" if bom else "") + df.to_csv(index=False, sep=sep), encoding="utf-8")
    return str(path)


def ngsim_table(ev: Event, *, n: int | None = None, y_jump_at: int | None = None, jump: float = 0.0,
                spike_at: int | None = None) -> pd.DataFrame:
    """Leader 1 driving ``ev`` and follower 2 30 m behind, lane 2, frames from 1, the 18 NGSIM columns in feet."""
    n = n or ev.n_samples
    y = 100.0 + ev.x[:n].copy()
    if y_jump_at is not None:
        y[y_jump_at:] += jump
    v = ev.v[:n].copy()
    if spike_at is not None:
        v[spike_at] += 25.0
    rows = []
    for vid, off, pre in ((1, 0.0, 0), (2, -30.0, 1)):
        d = pd.DataFrame(0.0, index=range(n), columns=list(NGSIM_COLUMNS))
        d["Vehicle_ID"], d["Frame_ID"], d["Lane_ID"], d["Preceding"] = vid, np.arange(n) + 1, 2, pre
        d["Total_Frames"], d["v_Class"] = n, 2
        d["Local_Y"], d["v_Vel"], d["v_Acc"] = (y + off) / FT, v / FT, ev.a[:n] / FT
        d["v_Length"], d["v_Width"], d["Local_X"] = 15.0, 6.0, 18.0
        rows.append(d)
    return pd.concat(rows, ignore_index=True)


def write_ngsim_txt(path: Path, df: pd.DataFrame, *, bom: bool = False) -> str:
    buf = io.StringIO()
    df.to_csv(buf, sep=" ", header=False, index=False, float_format="%.3f")
    path.write_text(("\ufeff" if bom else "") + buf.getvalue(), encoding="utf-8")
    return str(path)


def write_catalogue(folder: Path, *events: Event) -> str:
    save_catalogue(Catalogue(list(events), {e.event_id: "test" for e in events}), folder)
    return str(folder)


def cli(argv: list[str], capsys) -> tuple[int, str, list[str]]:
    code = main(argv)
    cap = capsys.readouterr()
    return code, cap.out, cap.err.strip().splitlines()


# ---------------------------------------------------------------------------------------------------- the corpus


def corpus(tmp: Path, shipped: Catalogue) -> list[tuple[str, str, str]]:
    """(case, path, regex the one error line must match: event, where, quantity)."""
    ev = shipped[0]
    n1 = ev.n_samples
    C: list[tuple[str, str, str]] = []
    # ---- per-event CSV (file rows: sample i is row i + 2)
    for jump in (60.0, 95.0):
        C.append((f"csv splice {jump:g} m", write_csv(tmp / f"splice{jump:g}.csv", event_frame(spliced(shipped, jump))),
                  rf"event mine:spliced: row {SPLICE_AT + 2} \(step from the previous sample\): dx/dt = [6-9]\d\d"
                  r"(\.\d)? m/s, beyond the bound of 45 m/s \(position jump of (6|9)\d\.\d m in one step"))
    C.append(("csv speed spike", write_csv(tmp / "spike.csv", event_frame(spiked(ev))),
              rf"event mine:spike: row {SPIKE_AT + 2} .*dx/dt - v = -12\.\d+ m/s, beyond the bound of 3 m/s"))
    C.append(("csv km/h", write_csv(tmp / "kmh.csv", event_frame(scaled(ev, "mine:kmh", v=3.6))),
              rf"event mine:kmh \(rows 2-{n1 + 1}\): dx/dt is 0\.28 x v .*km/h"))
    C.append(("csv feet", write_csv(tmp / "feet.csv", event_frame(scaled(ev, "mine:feet", x=1 / FT, v=1 / FT,
                                                                         a=1 / FT))),
              r"event mine:feet: row \d+: a\*v = \d+(\.\d+)? W/kg, beyond the bound of 160 W/kg .*feet passed as "
              r"metres"))
    C.append(("csv t in ms", write_csv(tmp / "ms.csv", event_frame(replaced(ev, event_id="mine:ms"), 1000.0)),
              rf"event mine:ms \(rows 2-{n1 + 1}\): the time step is 100 s, .*t in milliseconds"))
    short = replaced(ev, event_id="mine:short", x=ev.x[:5], v=ev.v[:5], a=ev.a[:5])
    C.append(("csv 5 rows", write_csv(tmp / "short.csv", event_frame(short)),
              r"event mine:short \(from row 2\): lasts 0\.4 s \(5 samples\), shorter than the minimum of 20 s"))
    df = event_frame(replaced(ev, event_id="mine:semi"))
    C.append(("csv ; separators", write_csv(tmp / "semi.csv", df, sep=";"),
              r"semi\.csv: neither a per-event CSV .*nor an NGSIM trajectory file .*separated by ';'"))
    C.append(("csv header typo", write_csv(tmp / "typo.csv", df.rename(columns={"event_id": "evnt_id"})),
              r"typo\.csv: neither a per-event CSV \(needs columns event_id, t, x, v\[, a\] in SI; missing event_id\)"))
    C.append(("csv follower_gap0", write_csv(tmp / "gap0.csv", df.assign(follower_gap0=-3.0)),
              r"gap0\.csv: column\(s\) follower_gap0 are not used: .*max\(0\.6 s x v0, 2 m\).*drop the column"))
    C.append(("csv follower_v0", write_csv(tmp / "v0.csv", df.assign(follower_v0=8.0)),
              r"v0\.csv: column\(s\) follower_v0 are not used"))
    # ---- NGSIM text (header-less, whitespace, feet; leader vehicle 1, frames from 1: sample i is frame i + 1)
    C.append(("ngsim splice", write_ngsim_txt(tmp / "splice.txt", ngsim_table(ev, y_jump_at=SPLICE_AT, jump=80.0)),
              rf"event ngsim:splice:f2_l1_0: vehicle 1 frame {SPLICE_AT + 1} \(step from the previous sample\): "
              r"dx/dt = \d+(\.\d)? m/s, beyond the bound of 45 m/s"))
    C.append(("ngsim speed spike", write_ngsim_txt(tmp / "spike.txt", ngsim_table(ev, spike_at=SPIKE_AT)),
              rf"event ngsim:spike:f2_l1_0: vehicle 1 frame {SPIKE_AT + 1} .*dx/dt - v = -12\.\d+ m/s"))
    C.append(("ngsim 5 rows", write_ngsim_txt(tmp / "five.txt", ngsim_table(ev, n=5)),
              r"five\.txt: no car-following event of at least 20 s"))
    table = ngsim_table(ev)
    C.append(("ngsim csv header typo", write_csv(tmp / "ngsim_typo.csv", table.rename(columns={"Local_Y": "Locl_Y"})),
              r"ngsim_typo\.csv: neither .*missing NGSIM column\(s\) Local_Y\)"))
    C.append(("ngsim csv ; separators", write_csv(tmp / "ngsim_semi.csv", table, sep=";"),
              r"ngsim_semi\.csv: neither .*separated by ';'"))
    # ---- catalogue folders (sample index and t)
    C.append(("catalogue splice", write_catalogue(tmp / "cat_splice", spliced(shipped, 75.0)),
              rf"event mine:spliced: sample {SPLICE_AT} \(t = 27\.7 s\) \(step from the previous sample\): dx/dt = "))
    C.append(("catalogue speed spike", write_catalogue(tmp / "cat_spike", spiked(ev)),
              rf"event mine:spike: sample {SPIKE_AT} \(t = 30\.0 s\) .*dx/dt - v = -12\.\d+ m/s"))
    C.append(("catalogue km/h", write_catalogue(tmp / "cat_kmh", scaled(ev, "mine:kmh", v=3.6)),
              r"event mine:kmh: sample 1 \(t = 0\.1 s\) .*dx/dt - v = .*so many that the units are likely wrong "
              r"\(.*median dx/dt = 0\.28 x v\)"))
    C.append(("catalogue feet", write_catalogue(tmp / "cat_feet", scaled(ev, "mine:feet", x=1 / FT, v=1 / FT,
                                                                         a=1 / FT)),
              r"event mine:feet: sample \d+ \(t = \d+\.\d s\): a\*v = "))
    C.append(("catalogue t in ms", write_catalogue(tmp / "cat_ms", replaced(ev, event_id="mine:ms", dt=100.0)),
              r"event mine:ms \(from sample 0 \(t = 0\.0 s\)\): the time step is 100 s"))
    C.append(("catalogue 5 rows", write_catalogue(tmp / "cat_short", short),
              r"event mine:short \(from sample 0 \(t = 0\.0 s\)\): lasts 0\.4 s \(5 samples\)"))
    C.append(("catalogue follower_gap0 -30", write_catalogue(tmp / "cat_gap", replaced(ev, follower_gap0=-30.0)),
              rf"event {re.escape(ev.event_id)}: follower_gap0 = -30 m is not a bumper-to-bumper gap >= -5 m"))
    C.append(("catalogue follower_v0 inf", write_catalogue(tmp / "cat_v0", replaced(ev, follower_v0=np.inf)),
              rf"event {re.escape(ev.event_id)}: follower_v0 = inf m/s is not a speed"))
    return C


def test_the_corpus_is_refused_through_the_cli(tmp_path, shipped, capsys):
    cases = corpus(tmp_path, shipped)
    failures = []
    for name, path, pattern in cases:
        code, _, err = cli(["data", "events", "--data", path], capsys)
        if not (code == 2 and len(err) == 1 and err[0].startswith("akhcfs: error: ")
                and path in err[0] and re.search(pattern, err[0])):
            failures.append((name, code, err))
    print(f"\n{len(cases)} broken inputs, {len(cases) - len(failures)} refused with one line naming where")
    assert not failures, failures
    assert len(cases) >= 23


def test_a_refusal_through_experiment_writes_nothing(tmp_path, shipped, capsys):
    path = write_csv(tmp_path / "splice.csv", event_frame(spliced(shipped, 80.0)))
    out = tmp_path / "out"
    code, _, err = cli(["experiment", "--data", path, "--split", "all", "--scenario", "HAAA", "--controller",
                        "cacc", "--events", "1", "--no-progress", "--out", str(out)], capsys)
    assert code == 2 and len(err) == 1 and f"row {SPLICE_AT + 2}" in err[0] and "dx/dt" in err[0]
    assert not out.exists() or not any(p.is_file() for p in out.rglob("*"))


def test_a_utf8_bom_is_accepted_in_every_text_format(tmp_path, first, capsys):
    ev = replaced(first, event_id="mine:bom")
    csv = write_csv(tmp_path / "bom.csv", event_frame(ev), bom=True)
    (e,) = load_events(csv)
    assert e.event_id == "mine:bom" and np.allclose(e.x, ev.x) and np.array_equal(e.v, ev.v)
    txt = write_ngsim_txt(tmp_path / "bom.txt", ngsim_table(first), bom=True)
    assert load_events(txt).ids == ["ngsim:bom:f2_l1_0"]
    ngsim_csv = write_csv(tmp_path / "ngsim_bom.csv", ngsim_table(first), bom=True)
    assert load_events(ngsim_csv).ids == ["ngsim:ngsim_bom:f2_l1_0"]
    code, out, err = cli(["data", "events", "--data", csv], capsys)
    assert code == 0 and "mine:bom" in out and err == []


# ---------------------------------------------------------------------------------------------------- splitting


def listed(out: str) -> pd.DataFrame:
    return pd.read_csv(io.StringIO(out), dtype={"event_id": str})


def test_split_a_spliced_csv_through_the_cli(tmp_path, shipped, capsys):
    ev = spliced(shipped, 80.0)
    path = write_csv(tmp_path / "splice.csv", event_frame(ev))
    code, out, err = cli(["data", "events", "--data", path, "--split-implausible", "--format", "csv"], capsys)
    assert code == 0
    df = listed(out)
    assert list(df.event_id) == ["mine:spliced#p0", "mine:spliced#p1"]
    assert list(df.n_samples) == [SPLICE_AT, shipped[1].n_samples]
    assert len(err) == 1 and err[0].startswith(f"note: {path}: split 1 event(s) at 1 implausible step(s): 2 piece(s) "
                                               "kept, 0 shorter than 20 s dropped")
    cat = load_events(path, on_implausible="split")
    p0, p1 = cat
    assert p0.x[0] == 0 and p1.x[0] == 0 and np.allclose(p1.x, shipped[1].x) and np.array_equal(p1.v, shipped[1].v)
    assert np.array_equal(p0.v, ev.v[:SPLICE_AT]) and p1.meta["first_sample"] == SPLICE_AT
    assert p1.meta["t_start_s"] == pytest.approx(SPLICE_AT * 0.1) and p1.meta["split_from"] == "mine:spliced"
    assert cat.manifest["implausible_split"]["pieces"] == {"mine:spliced": ["mine:spliced#p0", "mine:spliced#p1"]}
    # the experiment takes the flag too (the plan only)
    code, out, err = cli(["experiment", "--data", path, "--split-implausible", "--split", "all", "--scenario",
                          "HAAA", "--controller", "cacc", "--dry-run", "--out", str(tmp_path / "plan")], capsys)
    assert code == 0 and "split 1 event(s)" in "\n".join(err)


def test_split_a_speed_spike_cuts_the_sample_out(tmp_path, first):
    path = write_csv(tmp_path / "spike.csv", event_frame(spiked(first)))
    cat = load_events(path, on_implausible="split")
    assert cat.ids == ["mine:spike#p0", "mine:spike#p1"]
    assert [e.n_samples for e in cat] == [SPIKE_AT, first.n_samples - SPIKE_AT - 1]
    assert all(e.x[0] == 0 for e in cat) and np.array_equal(cat[1].v, first.v[SPIKE_AT + 1:])
    # a minimum of 27 s drops the second piece (25.2 s), which the report counts
    cat = load_events(path, on_implausible="split", min_duration=27.0)
    assert cat.ids == ["mine:spike#p0"] and cat.split_report is not None
    assert (cat.split_report.pieces_kept, cat.split_report.pieces_dropped) == (1, 1)


def test_split_an_ngsim_file_and_a_catalogue(tmp_path, shipped, capsys):
    ev = shipped[0]
    txt = write_ngsim_txt(tmp_path / "splice.txt", ngsim_table(ev, y_jump_at=SPLICE_AT, jump=80.0))
    cat = load_events(txt, on_implausible="split")
    assert cat.ids == ["ngsim:splice:f2_l1_0#p0", "ngsim:splice:f2_l1_0#p1"]
    assert [e.n_samples for e in cat] == [SPLICE_AT, ev.n_samples - SPLICE_AT]
    assert all(e.x[0] == 0 for e in cat) and cat[1].meta["start_frame"] == SPLICE_AT + 1
    folder = write_catalogue(tmp_path / "cat", spliced(shipped, 75.0), shipped[2])
    code, out, err = cli(["data", "events", "--data", folder, "--split-implausible", "--format", "csv"], capsys)
    assert code == 0 and len(err) == 1 and "2 piece(s) kept" in err[0]
    df = listed(out)
    assert list(df.event_id) == ["mine:spliced#p0", "mine:spliced#p1", shipped[2].event_id]
    assert list(df.split) == ["test"] * 3  # the pieces keep their event's split
    split = load_data(folder, on_implausible="split")
    assert split.manifest["data_version"] == split.data_version and split[1].x[0] == 0
    assert "split 1 event(s)" in capsys.readouterr().err  # load_data says what it split
    # units, not glitches: refused even when splitting
    kmh = write_catalogue(tmp_path / "kmh", scaled(ev, "mine:kmh", v=3.6))
    code, _, err = cli(["data", "events", "--data", kmh, "--split-implausible"], capsys)
    assert code == 2 and len(err) == 1 and "units are likely wrong" in err[0] and "not split" in err[0]


def test_validator_arguments():
    with pytest.raises(DataError, match="on_implausible must be one of refuse, split"):
        validate.screen([], prefix="x", on_implausible="drop")
    with pytest.raises(DataError, match="min_duration"):
        validate.screen([], prefix="x", min_duration=-1)
    with pytest.raises(DataError, match="max_speed must be a positive number"):
        validate.Bounds(max_speed=0)
    assert validate.MIN_DURATION_S == extract.DEFAULT_MIN_DURATION_S


def test_min_duration_applies_to_every_format(tmp_path, first):
    short = replaced(first, event_id="mine:short", x=first.x[:101], v=first.v[:101], a=first.a[:101])  # 10 s
    csv = write_csv(tmp_path / "short.csv", event_frame(short))
    folder = write_catalogue(tmp_path / "cat", short)
    for path in (csv, folder):
        with pytest.raises(DataError, match=r"lasts 10 s .*minimum of 20 s"):
            load_events(path)
        assert load_events(path, min_duration=10.0).ids == ["mine:short"]
    with pytest.raises(DataError, match="minimum of 20 s"):
        read_event_csv(csv)
    with pytest.raises(DataError, match="minimum of 20 s"):
        load_catalogue(folder)


def test_a_larger_speed_bound_is_an_option(tmp_path, first):
    fast = scaled(first, "mine:fast", x=4.3, v=4.3)  # up to 49.5 m/s
    path = write_csv(tmp_path / "fast.csv", event_frame(fast))
    with pytest.raises(DataError, match=r"(speed v|dx/dt) = .* beyond the bound of 45 m/s \(.*feet or km/h"):
        load_events(path)
    assert load_events(path, bounds=validate.Bounds(max_speed=55.0)).ids == ["mine:fast"]


# ---------------------------------------------------------------------------------------------------- real data


def test_the_shipped_catalogue_passes_and_most_of_it_in_feet_does_not(shipped):
    kept, report = validate.screen(list(shipped), prefix="shipped")
    assert len(kept) == len(shipped) >= 400 and report.events_split == 0
    refused = 0
    for e in shipped:
        try:
            validate.screen([scaled(e, e.event_id, x=1 / FT, v=1 / FT, a=1 / FT)], prefix="feet")
        except DataError:
            refused += 1
    # measured 315 of 475: the rest are slow, gentle events that are plausible driving in feet as in metres
    assert refused >= 0.6 * len(shipped)


@needs_shared
def test_the_raw_i80_sources_pass_at_any_duration():
    for events in (sources.read_emd(NGSIM_ROOT / sources.EMD_FILE, min_duration=0),
                   sources.read_teryzh(NGSIM_ROOT / sources.TERYZH_DIR, min_duration=0),
                   sources.read_coifman(NGSIM_ROOT / sources.COIFMAN_FILE, lanes=None, min_duration=0),
                   sources.read_zhu_mat(NGSIM_ROOT / sources.ZHU_MAT_FILE, min_duration=0)):
        kept, report = validate.screen(events, prefix="raw", min_duration=0)
        assert len(kept) == len(events) and report.events_split == 0


@pytest.mark.skipif(not US101.is_file(), reason="the raw US-101 slice (dev source in ../shared) is absent")
def test_the_raw_us101_slice_passes():
    cat = load_events(US101)
    assert len(cat) >= 90 and cat.split_report is None
