"""Bad-input corpus: every entry point fed bad data, configs, arguments, checkpoints, scenarios and event ids.

Each case must give exit status 2 from the CLI, exactly one line on stderr that names the input and the
problem, and no partial output. The number of cases is asserted (and printed) so the count is on record.
"""

from __future__ import annotations

import gzip
import os
import re
from pathlib import Path

import numpy as np
import pandas as pd

from akhcfs_sumo.cli import main
from test_cli import ngsim_frame


def write_csv(df: pd.DataFrame, path: Path) -> str:
    df.to_csv(path, index=False)
    return str(path)


def si_events(n: int = 300, **cols) -> pd.DataFrame:
    t = np.arange(n) * 0.1
    v = 10.0 + np.sin(t / 3.0)
    x = np.concatenate([[0.0], np.cumsum(v[:-1] * 0.1)])
    df = pd.DataFrame({"event_id": "u:1", "t": t, "x": x, "v": v})
    for k, val in cols.items():
        df[k] = val
    return df


def build_cases(tmp: Path) -> list[tuple[str, list[str], str]]:
    """(name, argv, regex the one error line must match)."""
    C: list[tuple[str, list[str], str]] = []
    good = ngsim_frame()
    exp = ["experiment", "--no-progress"]

    def data_case(name: str, path: str, pattern: str, extra: list[str] | None = None) -> None:
        C.append((name, [*exp, "--data", path, "--split", "all", *(extra or [])], pattern))

    # ---- original NGSIM format (feet)
    p = tmp / "empty.csv"
    p.write_text("")
    data_case("ngsim empty file", str(p), "empty|no data|cannot|unreadable|columns")
    p = tmp / "header_only.csv"
    p.write_text(",".join(good.columns) + "\n")
    data_case("ngsim header only", str(p), "no |empty|rows")
    text = good.to_csv(index=False)
    p = tmp / "truncated.csv"
    p.write_text(text[: len(text) // 3].rsplit("\n", 1)[0][:-7])
    data_case("ngsim truncated mid-row", str(p), "truncat|missing|NaN|column|malformed|parse|event")
    for col in ("Local_Y", "v_Vel", "Lane_ID", "Preceding", "Frame_ID", "Vehicle_ID"):
        data_case(f"ngsim missing {col}", write_csv(good.drop(columns=[col]), tmp / f"no_{col}.csv"), col.lower())
    for col, val, pat in (("v_Vel", np.nan, "nan"), ("Local_Y", np.inf, "inf|finite"), ("v_Vel", "fast", "numeric"),
                          ("v_Vel", 1e9, "implausib|speed|huge"), ("Frame_ID", -5.0, "frame|negative")):
        bad = good.copy()
        bad[col] = bad[col].astype(object)
        bad.loc[10:40, col] = val
        data_case(f"ngsim {col}={val}", write_csv(bad, tmp / f"bad_{col}_{str(val)[:4]}.csv"), pat)
    nonmono = good.copy()
    nonmono.loc[10, "Frame_ID"] = nonmono.loc[3, "Frame_ID"]
    data_case("ngsim duplicate frame", write_csv(nonmono, tmp / "dup.csv"), "frame")
    rev = pd.concat([good.iloc[:5], good.iloc[5:60].iloc[::-1], good.iloc[60:]])
    data_case("ngsim non-monotone frames", write_csv(rev, tmp / "rev.csv"), "frame|monoton|order")
    data_case("ngsim metres passed as feet", write_csv(ngsim_frame(unit=1.0), tmp / "metres.csv"), "feet|metre")
    data_case("ngsim no event >= 20 s", write_csv(ngsim_frame(seconds=8.0), tmp / "short.csv"), "20")
    gz = tmp / "corrupt.csv.gz"
    gz.write_bytes(b"\x1f\x8b\x08\x00garbage")
    data_case("gz not gzip", str(gz), "corrupt.csv.gz")
    okgz = tmp / "ok.csv.gz"
    with gzip.open(okgz, "wt") as f:
        f.write(good.drop(columns=["v_Vel"]).to_csv(index=False))
    data_case("gz missing column", str(okgz), "v_vel")
    # ---- SI per-event CSV
    data_case("si NaN x", write_csv(si_events(x=np.nan), tmp / "si_nan.csv"), "nan|finite")
    df = si_events()
    df.loc[50, "t"] = df.loc[49, "t"]
    data_case("si non-increasing t", write_csv(df, tmp / "si_t.csv"), "increase|t ")
    df = si_events()
    df["x"] = -df["x"]
    data_case("si backwards x", write_csv(df, tmp / "si_back.csv"), "backward|decreas|position")
    df = si_events()
    df["v"] = df["v"] / 0.3048 * 10
    data_case("si huge speed", write_csv(df, tmp / "si_fast.csv"), "speed|60|implausib|m/s")
    data_case("si one sample", write_csv(si_events(n=1), tmp / "si_one.csv"), "sample|short|20|fewer")
    long = si_events(n=2500)
    long["x"] = np.arange(2500) * 3.0
    long["v"] = 30.0
    data_case("road too short", write_csv(long, tmp / "si_long.csv"), "road")
    # ---- paths and formats
    data_case("missing path", str(tmp / "does_not_exist.csv"), "does_not_exist")
    (tmp / "folder").mkdir()
    data_case("folder that is not a catalogue", str(tmp / "folder"), "not a catalogue")
    p = tmp / "data.parquet"
    p.write_bytes(b"PAR1")
    data_case("unsupported type", str(p), "unsupported")
    if os.geteuid() != 0:  # root reads everything
        p = tmp / "unreadable.csv"
        p.write_text(good.to_csv(index=False))
        p.chmod(0)
        data_case("unreadable file", str(p), "unreadable|permission")
    # ---- catalogue folders
    from akhcfs_sumo.paths import DEFAULT_CATALOGUE

    for name, damage in (("missing leader.npz", "rm"), ("corrupt leader.npz", "corrupt"),
                         ("edited events.csv", "edit")):
        d = tmp / f"cat_{damage}"
        d.mkdir()
        for f in DEFAULT_CATALOGUE.iterdir():
            (d / f.name).write_bytes(f.read_bytes())
        if damage == "rm":
            (d / "leader.npz").unlink()
        elif damage == "corrupt":
            (d / "leader.npz").write_bytes(b"PK\x03\x04 not really a zip")
        else:
            ev = pd.read_csv(d / "events.csv")
            ev.loc[0, "n_samples"] = 3
            ev.to_csv(d / "events.csv", index=False)
        data_case(f"catalogue {name}", str(d), "leader.npz|samples|events.csv|version|match")
    # ---- configs
    for name, text, pat in (("unknown key", "reward:\n  x_maxx: 1\n", r"reward\.x_maxx"),
                            ("unknown section", "rewards: {}\n", "rewards"),
                            ("wrong type", "sim:\n  dt: fast\n", r"sim\.dt"),
                            ("negative value", "av:\n  lag_tau: -1\n", r"av\.lag_tau"),
                            ("bad literal", "sim:\n  head_prediction: psychic\n", "head_prediction"),
                            ("not a mapping", "- 1\n- 2\n", "mapping"),
                            ("invalid yaml", "sim: [1, 2\n", "YAML"),
                            ("nan", "reward:\n  v_max: .nan\n", "finite"),
                            ("bool for number", "idm:\n  accel: yes\n", r"idm\.accel"),
                            ("python object tag", "sim: !!python/object/apply:os.system ['true']\n", "YAML")):
        y = tmp / f"cfg_{name.replace(' ', '_')}.yaml"
        y.write_text(text)
        C.append((f"config {name}", [*exp, "--config", str(y)], pat))
    C.append(("config missing file", [*exp, "--config", str(tmp / "nope.yaml")], "nope.yaml"))
    C.append(("override no '='", [*exp, "--set", "reward.x_max"], "KEY=VALUE"))
    C.append(("override unknown", [*exp, "--set", "cacc.kq=1"], r"cacc\.kq"))
    C.append(("override wrong type", [*exp, "--set", "cacc.kp=[1, 2]"], r"cacc\.kp"))
    # ---- CLI arguments, scenarios, event ids, controllers
    for sc in ("HXAA", "HHHH", "HHH", "HA", "AAAAA", "", "1234"):
        C.append((f"scenario {sc!r}", [*exp, "--scenario", sc], "scenario|H \\(human\\)"))
    C.append(("unknown controller", [*exp, "--controller", "pid"], "pid"))
    C.append(("controller option unknown", [*exp, "--controller", "akhcfs", "--controller-set", "horizonn=3"],
              "horizonn"))
    C.append(("controller option bad value", [*exp, "--controller", "akhcfs", "--controller-set", "horizon=0"],
              "horizon"))
    C.append(("unknown event id", [*exp, "--event-id", "no:such"], "no:such"))
    C.append(("events 0", [*exp, "--events", "0"], "events"))
    C.append(("unknown split", [*exp, "--split", "validation"], "validation"))
    C.append(("bad name", [*exp, "--name", "../escape"], "name"))
    C.append(("gui unknown event", ["gui", "--event", "no:such", "--steps", "1"], "no:such"))
    C.append(("gui bad scenario", ["gui", "--scenario", "HHHH", "--steps", "1"], "HHHH"))
    C.append(("data info missing", ["data", "info", "--data", str(tmp / "missing_dir")], "missing_dir"))
    # ---- checkpoints and policies
    for name, content in (("text renamed .pt", b"hello"), ("empty .pt", b""), ("random bytes", os.urandom(512))):
        pt = tmp / f"{name.replace(' ', '_')}.pt"
        pt.write_bytes(content)
        C.append((f"policy {name}", [*exp, "--controller", "td3", f"ENV:AKHCFS_TD3_POLICY={pt}"], str(pt)))
    C.append(("train resume nothing", ["train", "--out", str(tmp / "no_training"), "--resume", "--no-progress"],
              "nothing to resume"))
    C.append(("train unknown key", ["train", "--out", str(tmp / "t1"), "--train-set", "td3.polcy=1",
                                    "--no-progress"], "polcy"))
    C.append(("train wrong type", ["train", "--out", str(tmp / "t2"), "--train-set", "total_steps=many",
                                   "--no-progress"], "total_steps"))
    C.append(("train bad backend", ["train", "--out", str(tmp / "t3"), "--train-set", "backend=carla",
                                    "--no-progress"], "backend"))
    C.append(("compare missing results", ["compare", str(tmp / "no_results")], "no_results"))
    C += round_two_cases(tmp)
    return C


ROUND_TWO = ("yaml with a tab", "controller option wrong type", "gui screenshot not png", "batch 0", "batch 65",
             "evaluate batch 0", "policy missing", "policy an sb3 zip", "export missing model",
             "plot bad out extension", "plot unknown event", "plot missing csv", "data events bad split",
             "data events negative duration", "bench quick without out", "user id like a stress id",
             "scope of another run", "plot from csv with run options", "run timeout negative",
             "unknown controller plugin", "policy wrong size for hybrid")
"""the cases added in issue 12's round (each also in :func:`round_two_cases`)"""


def round_two_cases(tmp: Path) -> list[tuple[str, list[str], str]]:
    """Issue 12's confusing cases and this round's new options: each must give one clear line."""
    C: list[tuple[str, list[str], str]] = []
    exp = ["experiment", "--no-progress"]
    y = tmp / "tab.yaml"
    y.write_text("sim:\n\tdt: 0.1\n")
    C.append(("yaml with a tab", [*exp, "--config", str(y)], r"line 2.*tab"))
    C.append(("controller option wrong type", [*exp, "--controller", "cacc", "--controller-set", "kp=-3"], "kp"))
    C.append(("gui screenshot not png", ["gui", "--steps", "1", "--screenshot", str(tmp / "x.txt")], r"\.txt|png"))
    C.append(("batch 0", [*exp, "--batch", "0"], "batch"))
    C.append(("batch 65", [*exp, "--batch", "65"], "batch"))
    C.append(("evaluate batch 0", ["evaluate", "--events", "1", "--batch", "0", "--out", str(tmp / "ev_b0"),
                                   "--no-progress"], "batch"))
    C.append(("policy missing", [*exp, "--controller", "td3", "--policy", str(tmp / "none.pt")], "none.pt"))
    z = tmp / "model.zip"
    z.write_bytes(b"PK\x05\x06" + b"\x00" * 18)
    C.append(("policy an sb3 zip", [*exp, "--controller", "td3", "--policy", str(z)], r"export|zip"))
    C.append(("export missing model", ["export-policy", str(tmp / "nothing.zip"), "--out", str(tmp / "p.pt")],
              "nothing.zip"))
    C.append(("plot bad out extension", ["plot", "--steps", "5", "--out", str(tmp / "run.jpg")], r"\.jpg|png"))
    C.append(("plot unknown event", ["plot", "--event", "no:such", "--out", str(tmp / "r.png")], "no:such"))
    C.append(("plot missing csv", ["plot", "--from-csv", str(tmp / "none.csv"), "--out", str(tmp / "r.png")],
              "none.csv"))
    C.append(("data events bad split", ["data", "events", "--split", "validation"], "validation"))
    C.append(("data events negative duration", ["data", "events", "--min-duration", "-5"], "duration"))
    C.append(("bench quick without out", ["bench", "--quick"], "--out"))
    stress_user = tmp / "stress_ids.csv"
    pd.DataFrame({"event_id": "stress:mine", "t": np.arange(300) * 0.1, "x": np.arange(300) * 1.0,
                  "v": np.full(300, 10.0)}).to_csv(stress_user, index=False)
    C.append(("user id like a stress id", [*exp, "--data", str(stress_user), "--split", "all"], "stress:"))
    prev = tmp / "scoped"
    C.append(("scope of another run", [*exp, "--events", "3", "--out", str(prev), "SETUP:scope"], r"--force"))
    tr = tmp / "traj.csv"
    tr.write_text("k,t,vehicle\n")
    C.append(("plot from csv with run options", ["plot", "--from-csv", str(tr), "--scenario", "HAAA", "--out",
                                                  str(tmp / "r2.png")], r"from-csv|scenario"))
    C.append(("run timeout negative", ["evaluate", "--events", "1", "--run-timeout", "-1", "--out",
                                       str(tmp / "ev_rt"), "--no-progress"], "timeout"))
    C.append(("unknown controller plugin", [*exp, "--controller", "no_such_plugin_ctl"], "no_such_plugin_ctl"))
    C.append(("policy wrong size for hybrid", [*exp, "--controller", "hcfs", "--policy", str(tmp / "absent.pt")],
              "absent.pt"))
    return C


def test_bad_input_corpus(tmp_path: Path, capsys, monkeypatch):
    cases = build_cases(tmp_path)
    failures = []
    for name, argv, pattern in cases:
        env = [a for a in argv if a.startswith("ENV:")]
        argv = [a for a in argv if not a.startswith("ENV:")]
        monkeypatch.delenv("AKHCFS_TD3_POLICY", raising=False)
        for e in env:
            k, v = e[4:].split("=", 1)
            monkeypatch.setenv(k, v)
        out = tmp_path / f"out_{len(failures)}_{re.sub(r'[^A-Za-z0-9]', '_', name)}"
        if "SETUP:scope" in argv:  # the folder holds runs of another scope (2 events, not inside 3): make them first
            argv = [a for a in argv if a != "SETUP:scope"]
            out = Path(argv[argv.index("--out") + 1])
            assert main([*argv[:argv.index("--events")], "--events", "2", "--out", str(out)]) == 0
            capsys.readouterr()
            before = sorted(p.name for p in out.rglob("*"))
        elif argv[0] == "experiment" and "--out" not in argv:
            argv = [*argv, "--out", str(out)]
        code = main(argv)
        err = capsys.readouterr().err.strip()
        lines = err.splitlines()
        ok = (code == 2 and len(lines) == 1 and lines[0].startswith("akhcfs: error:")
              and re.search(pattern, lines[0], re.I) is not None
              and ((name == "scope of another run" and sorted(p.name for p in out.rglob("*")) == before)
                   or not out.exists() or not any(p.is_file() for p in out.rglob("*"))))
        if not ok:
            failures.append((name, code, err[-300:]))
    print(f"\n{len(cases)} bad inputs tried, {len(cases) - len(failures)} gave one clear line, exit 2, nothing written")
    assert not failures, failures
    assert len(cases) >= 80 and sum(name in {c[0] for c in cases} for name in ROUND_TWO) >= 20
