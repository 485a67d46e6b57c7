#!/usr/bin/env python3
"""Merges Google Benchmark JSON (metapref) and run_torch_reference JSON into a table of median
times and ratios (torch median / metapref median: > 1 means metapref is faster)."""
import argparse
import json
import platform
import re
import statistics

# metapref benchmark name -> (workload, torch case, GEMM GFLOP at d_in 43 from the reference table)
WORKLOADS = {
    "BM_forward": ("forward", "a"),
    "BM_inner_step": ("inner_step", "b"),
    "BM_adaptation_40": ("adaptation_40", "c"),
    "BM_outer_2nd_k1": ("outer_2nd_k1", "d"),
    "BM_outer_2nd_k2": ("outer_2nd_k2", "d2"),
    "BM_outer_1st_k1": ("outer_1st_k1", "e"),
    "BM_sac_update": ("sac_update", "f"),
}
PEAK_GFLOPS_PER_CORE = 229.0  # AVX-512 FMA peak of this machine (../shared/baselines/README.md)


def parse_metapref(paths):
    times = {}   # (workload, d_in, threads) -> list of seconds
    gflop = {}   # (workload, d_in, threads) -> GFLOP per iteration
    for path in paths:
        with open(path) as f:
            data = json.load(f)
        for b in data["benchmarks"]:
            if b.get("run_type") == "aggregate":
                continue
            name = b["run_name"] if "run_name" in b else b["name"]
            base = name.split("/")[0]
            if base not in WORKLOADS:
                continue
            workload = WORKLOADS[base][0]
            d = re.search(r"d_in:(\d+)", name)
            t = re.search(r"threads:(\d+)", name)
            d_in = int(d.group(1)) if d else 43
            thr = int(t.group(1)) if t else 1
            unit = {"ns": 1e-9, "us": 1e-6, "ms": 1e-3, "s": 1.0}[b.get("time_unit", "ns")]
            key = (workload, d_in, thr)
            times.setdefault(key, []).append(b["real_time"] * unit)
            for cname in ("GFLOP", "GFLOP/s"):
                if cname == "GFLOP" and cname in b:
                    gflop[key] = b[cname]
            if "GFLOP/s" in b and key not in gflop:
                gflop[key] = b["GFLOP/s"] * b["real_time"] * unit
    return times, gflop


def parse_torch(path):
    with open(path) as f:
        data = json.load(f)
    res = {}
    for r in data["results"]:
        if r["impl"] not in ("bmm", "-"):
            continue
        res[(r["case"], r["d_in"], r["threads"])] = r["median_s"]
    return res, data.get("meta", {})


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--metapref", nargs="+", required=True)
    ap.add_argument("--torch", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--blas", default="ON")
    args = ap.parse_args()
    mtimes, mgflop = parse_metapref(args.metapref)
    torch, meta = parse_torch(args.torch)
    rows = []
    for (workload, d_in, thr), ts in sorted(mtimes.items()):
        case = next(c for (w, c) in WORKLOADS.values() if w == workload)
        tkey = (case, 43 if case == "f" else d_in, thr)
        m_med = statistics.median(ts)
        t_med = torch.get(tkey)
        g = mgflop.get((workload, d_in, thr))
        row = {"workload": workload, "d_in": d_in, "threads": thr,
               "metapref_median_ms": round(m_med * 1e3, 3),
               "torch_median_ms": round(t_med * 1e3, 3) if t_med else None,
               "ratio": round(t_med / m_med, 3) if t_med else None}
        if g:
            row["metapref_gflops"] = round(g / m_med, 1)
            row["fraction_of_peak"] = round(g / m_med / (PEAK_GFLOPS_PER_CORE * thr), 3)
        rows.append(row)
    print(f"{'workload':15s} {'d_in':>4s} {'thr':>3s} {'metapref ms':>12s} {'torch ms':>10s} {'ratio':>6s} {'GFLOP/s':>8s} {'peak':>5s}")
    for r in rows:
        tm = f"{r['torch_median_ms']:10.2f}" if r["torch_median_ms"] is not None else f"{'-':>10s}"
        ra = f"{r['ratio']:6.2f}" if r["ratio"] is not None else f"{'-':>6s}"
        gf = f"{r.get('metapref_gflops', 0):8.1f}"
        pk = f"{100 * r.get('fraction_of_peak', 0):4.0f}%"
        print(f"{r['workload']:15s} {r['d_in']:4d} {r['threads']:3d} {r['metapref_median_ms']:12.2f} {tm} {ra} {gf} {pk}")
    with open(args.out, "w") as f:
        json.dump(rows, f, indent=1)
        f.write("\n")
    print(f"# machine: {platform.processor() or platform.machine()}, {platform.platform()}; "
          f"metapref products: metapref's AVX-512 kernels where the CPU has them (-march=native), else "
          f"{'Eigen + OpenBLAS (EIGEN_USE_BLAS)' if args.blas == 'ON' else 'Eigen'}; "
          f"torch {meta.get('torch', '?')} openblas core {meta.get('openblas_corename', '?')}")
    print(f"# wrote {args.out}")


if __name__ == "__main__":
    main()
