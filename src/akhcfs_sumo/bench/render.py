"""``benchmarks/RESULTS.md``: the benchmark results as readable tables.

:func:`render_markdown` renders what a result holds: each section only where it was measured, and the sizes the
run used (the quick mode's smaller task lists and memory checkpoints as well as the full run's). It renders a live
result (int keys of the memory checkpoints) and one reloaded from ``results.json`` (str keys) to the same text.
"""

from __future__ import annotations

from typing import Any

SKIPPED_TITLES: dict[str, str] = {"td3_vs_sb3": "TD3 training throughput vs Stable-Baselines3"}
"""The title of each benchmark section a run can skip (``results.json``'s ``skipped``)."""


def _first_use(f: dict[str, Any]) -> list[str]:
    t = f["targets"]
    lines = ["## First use: AK-HCFS from an empty numba cache (compile included) and again", "",
             "Each command runs in a child process, first with `NUMBA_CACHE_DIR` pointed at a new empty folder "
             "(cold: every kernel it calls is compiled), then again with the cache that run wrote (warm). Peak "
             "memory: the largest process (`wait4`, as GNU `time -v`), and the largest sum over the process tree "
             "at once (sampled every 0.2 s).", "",
             "| command | cold wall [s] | cold peak [MB] | cold tree peak [MB] | warm wall [s] | warm peak [MB] | "
             "compile [s] | target |", "|---|---|---|---|---|---|---|---|"]
    for r in f["commands"].values():
        c, w = r["cold"], r["warm"]
        lines.append(f"| `{r['command']}` | {c['wall_s']} | {c['peak_rss_mb']:,} | {c['peak_tree_rss_mb']} | "
                     f"{w['wall_s']} | {w['peak_rss_mb']:,} | {r['compile_s']} | cold <= {t['wall_s']:g} s, "
                     f"<= {t['peak_rss_mb']:,.0f} MB |")
    return lines


def _cosim(c: dict[str, Any]) -> list[str]:
    return [
        "## Co-simulation throughput: Python-controlled CACC vs SUMO-only (same platoon, same events)", "",
        "| scenario | events | repeats | Python CACC [steps/s] | SUMO-only floor [steps/s] | ratio | target |",
        "|---|---|---|---|---|---|---|",
        f"| {c['scenario']} | {c['events']} | {c['repeats']} | {c['python_cacc_steps_per_s']:,} | "
        f"{c['sumo_only_steps_per_s']:,} | {c['ratio']:.3f} | >= {c['target_ratio']} |", "",
        "The Python-controlled run decides every AV's command each step (CACC, Eqs. 3-5), applies the lag of "
        "Eq. (22), reads the whole platoon back, checks gaps and records the trace; the floor only replays the "
        "head (humans on SUMO's IDM, AVs on SUMO's own CACC model). Both include SUMO reload and insertion.",
    ]


def _batch(b: dict[str, Any]) -> list[str]:
    fast = any("fast_cacc_steps_per_s" in r for r in b["by_slots"])
    lines = ["## Many platoons per SUMO simulation: Python-controlled CACC vs SUMO-only, by batch size", "",
             f"{b['runs']} runs ({b['events']} test events x {b['scenarios']} scenarios, {b['steps']:,} steps), "
             f"median of {b['repeats']} interleaved repetitions per batch size B. Python CACC decides every AV every "
             "step, reads every vehicle's position and speed back and keeps the trace (no emissions); the floor "
             "steps the same platoons on the same roads, refilled the same way, with every follower on SUMO's "
             "own models and only the heads' replay set."]
    if fast:
        lines += ["", "The Python-controlled batch runs twice: libsumo's calls through SWIG one by one, and through "
                      "the C++ fast step (`sim/fast_step.py`, `csrc/fast_step.cpp`: the speeds set, the step and the "
                      "reads in one call, the same runs bit for bit).", "",
                  "| B | Python CACC, SWIG [steps/s] | Python CACC, C++ fast step [steps/s] | SUMO-only [steps/s] | "
                  "ratio, SWIG | ratio, fast step |", "|---|---|---|---|---|---|"]
        for r in b["by_slots"]:
            lines.append(f"| {r['slots']} | {r['python_cacc_steps_per_s']:,} | {r['fast_cacc_steps_per_s']:,} | "
                         f"{r['sumo_only_steps_per_s']:,} | {r['ratio']} | {r['ratio_fast']} |")
    else:
        lines += ["", "| B | Python CACC steps/s | SUMO-only steps/s | ratio |", "|---|---|---|---|"]
        for r in b["by_slots"]:
            lines.append(f"| {r['slots']} | {r['python_cacc_steps_per_s']:,} | {r['sumo_only_steps_per_s']:,} | "
                         f"{r['ratio']} |")
    lines += ["", f"Fastest Python CACC at B = {b['best_slots']} (the default is {b['default_slots']})."]
    if "target_ratio_fast" in b:
        lines[-1] += f" Target: ratio >= {b['target_ratio_fast']} through the C++ fast step" + (
            "." if fast else f"; the fast step was not measured: {b.get('fast_step', 'unavailable')}.")
    return lines


def _controllers(c: dict[str, Any]) -> list[str]:
    lines = [f"## Controllers in the co-simulation ({c['events']} test events x {c['scenarios']} "
             "four-follower scenarios, one core)", "",
             "| controller | steps/s | us/step | ratio to SUMO-only | paper-scale (4,157,745 steps) [core-h] |",
             "|---|---|---|---|---|",
             f"| SUMO-only floor | {c['sumo_only']['steps_per_s']:,} | {c['sumo_only']['us_per_step']} | 1 | |"]
    for k in ("cacc", "td3", "hcfs", "akhcfs"):
        if k in c:
            r = c[k]
            lines.append(f"| {k} | {r['steps_per_s']:,} | {r['us_per_step']} | {r['ratio_to_sumo_only']} | "
                         f"{r['projected_paper_scale_core_h']} |")
    if "projected_td3_hcfs_akhcfs" in c:
        p = c["projected_td3_hcfs_akhcfs"]
        lines += ["", f"Projected paper-scale evaluation of TD3 + HCFS + AK-HCFS: {p['core_hours']} core-hours, "
                      f"{p['wall_h_2_cores_ideal']} h on this 2-core machine at ideal parallel efficiency "
                      f"(target < {p['target_wall_h']} h; the measured efficiency is in the sweep section)."]
    return lines


def _latency(a: dict[str, Any]) -> list[str]:
    lines = [f"## AK-HCFS decision latency (full {a['iterations']}-iteration MCTS, one core, "
             f"{a['scenario']}, {a['events']} test events)", "",
             f"Each decision timed {a.get('timings', 1)} times, the fastest kept; the settings interleaved decision "
             "by decision. `same as default`: decisions whose record (command, N, P_N, R, H) equals the default "
             "kernel's at that depth.", "",
             "| setting | depth | kernel | decisions | share with MCTS | p50 [ms] | p99 [ms] | max [ms] | "
             "MCTS-only p50 | MCTS-only p99 | same as default |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for k, r in a.items():
        if isinstance(r, dict) and "p99_ms" in r:
            same = f"{r['same_as_default']} of {r['decisions']}" if "same_as_default" in r else ""
            lines.append(f"| {k} | {r.get('depth', '')} | {r.get('kernel', '')} | {r['decisions']} | "
                         f"{r['mcts_share']} | {r['p50_ms']} | {r['p99_ms']} | {r['max_ms']} | {r['mcts_p50_ms']} | "
                         f"{r['mcts_p99_ms']} | {same} |")
    hist = ""
    if "depth_N" in a:
        hist = f" N histogram (depth N): {a['depth_N']['N_histogram']} (N = 0: TD3 alone, no search)."
    return [*lines, "", f"Target p99 <= {a['target_p99_ms']} ms at depth M.{hist}"]


def _td3(t: dict[str, Any]) -> list[str]:
    lines = ["## TD3 training throughput vs Stable-Baselines3 (same env, same hyperparameters: actor 32-16 "
             "tanh, critics 64-64 tanh (SB3 has one activation), buffer 20000, batch 100, update every 50, "
             "1k warm-up; one thread each)", "",
             "| env | ours [steps/s] | SB3 [steps/s] | ratio | target |", "|---|---|---|---|---|"]
    for env, r in t.items():
        if "error" in r:
            lines.append(f"| {env} | error: {r['error']} | | | |")
        else:
            lines.append(f"| {env} | {r['ours_steps_per_s']:,} | {r['sb3_steps_per_s']:,} | {r['ratio']} | "
                         f">= {r['target_ratio']} |")
    return lines


def _memory(m: dict[str, Any]) -> str:
    """The memory sentence, over whichever checkpoints were measured (in run order)."""
    at = sorted(m["at"].values(), key=lambda v: int(v["runs"]))  # int keys in a live run, str keys after JSON
    rss = ", ".join(f"{v['rss_mb']} MB at {v['runs']} runs" for v in at)
    peak = " / ".join(f"{v['peak_rss_mb']}" for v in at)
    return (f"Memory per worker over a {m['runs']}-run sweep ({m['controller']}, {m['workers']} workers, "
            f"no worker recycling): RSS {rss}; peak {peak} MB (flat: {m['flat']}).")


def _sweep(w: dict[str, Any]) -> list[str]:
    lines: list[str] = []
    if "throughput" in w:
        t = w["throughput"]
        batched = any(isinstance(v, dict) and "unbatched" in v for v in t.values())
        lines += [f"## Sweep throughput ({t['events']} test events x {t['scenarios']} scenarios per controller, "
                  f"{t['workers']} worker)", ""]
        if batched:
            lines += [f"Each controller's runs unbatched (every run alone in the worker's SUMO, the path before "
                      f"batching) and batched ({t['batch_slots']} runs per SUMO simulation), in the same run; "
                      f"AK-HCFS on {t.get('events_akhcfs', t['events'])} events.", "",
                      "| controller | runs | sim-steps/s per core, unbatched | batched | batched / unbatched | "
                      "runs/min (batched, end to end) |", "|---|---|---|---|---|---|"]
        else:
            lines += ["| controller | runs | runs/min | runs/min per busy core | sim-steps/s per core |",
                      "|---|---|---|---|---|"]
        for c, r in t.items():
            if isinstance(r, dict) and "runs" in r:
                if batched and "unbatched" in r:
                    if r.get("options_unbatched", r.get("options")) != r.get("options"):
                        c = f"{c} (alone: {_opts(r['options_unbatched'])}; batched: {_opts(r['options'])})"
                    if r.get("energy") is False:
                        c = f"{c} (both paths without energy: `--no-energy`)"
                    lines.append(f"| {c} | {r['runs']} | {r['unbatched']['steps_per_s_per_core']:,} | "
                                 f"{r['steps_per_s_per_core']:,} | {r['batched_over_unbatched']} | "
                                 f"{r['runs_per_min']:,} |")
                else:
                    lines.append(f"| {c} | {r['runs']} | {r['runs_per_min']:,} | {r['runs_per_min_per_core']:,} | "
                                 f"{r['steps_per_s_per_core']:,} |")
    if "parallel_efficiency" in w:
        e = w["parallel_efficiency"]
        lines += ["", f"Parallel efficiency ({e['controller']}, {e['runs']} runs): T1 = {e['t1_s']} s, T2 = "
                      f"{e['t2_s']} s, efficiency T1 / (2 T2) = {e['efficiency']} (target >= 0.9)."]
    for key, what in (("projection", ""), ("projection_fastest", ", AK-HCFS with `mcts_kernel: decided_fast_tanh`"),
                      ("projection_no_energy", ", without energy: `--no-energy`")):
        if key not in w:
            continue
        pj = w[key]
        lines += ["", f"Projected paper-scale evaluation ({pj['steps_per_controller']:,} steps per controller, "
                      f"{pj['workers']} workers at the measured efficiency{what}): "
                  + ", ".join(f"{k} {v} h" for k, v in pj["per_controller_h"].items())
                  + f"; all four {pj['total_h']} h = {round(60 * pj['total_h'], 1)} min ({pj['core_h']} core-h); "
                  f"TD3 + HCFS + AK-HCFS "
                  f"{round(sum(v for k, v in pj['per_controller_h'].items() if k != 'cacc'), 3)} h."]
    if "memory" in w and w["memory"].get("at"):
        lines += ["", _memory(w["memory"])]
    return lines


def _opts(o: dict[str, Any]) -> str:
    """Controller options as ``key=value`` (``defaults`` if none)."""
    return ", ".join(f"{k}={v}" for k, v in o.items()) or "defaults"


def render_markdown(res: dict[str, Any]) -> str:
    """Readable tables of a benchmark result (live, or reloaded from ``results.json``): what was measured."""
    m = res["machine"]
    lines = [
        "# Benchmarks", "",
        f"Measured {res['date']} on {m['cpu']} ({m['cores']} cores, {m['memory_gib']} GiB), {m['os']}; "
        f"code {res['code_version']}; " + ", ".join(f"{k} {v}" for k, v in res["versions"].items()) + ".",
        "Reproduce with `make bench`. Each figure compares against the simulator's own floor in the same run.",
    ]
    if res.get("quick"):
        lines += ["", "Quick run (`akhcfs bench --quick`): a smoke run of every benchmark on small task lists; its "
                      "figures are not comparable with a full run's."]
    sections = (("first_use", _first_use), ("cosim_vs_floor", _cosim), ("batch_vs_floor", _batch),
                ("controllers", _controllers),
                ("akhcfs_latency", _latency),
                ("td3_vs_sb3", _td3), ("sweep", _sweep))
    for key, render in sections:
        if key in res:
            lines += ["", *render(res[key])]
        elif key in res.get("skipped", {}):
            lines += ["", f"## {SKIPPED_TITLES.get(key, key)}", "", f"Not measured: {res['skipped'][key]}."]
    return "\n".join(lines) + "\n"
