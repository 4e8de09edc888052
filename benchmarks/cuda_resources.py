"""Registers, stack and local memory of every rmib CUDA kernel on sm_90 (H100, H200), and the occupancy
they allow: what the compiled code says about the GPU step (issue 6), measured without a GPU.

    pip install nvidia-cuda-cuobjdump     # NVIDIA's cuobjdump (the CUDA 13 one matches Warp 1.20's NVRTC)
    python benchmarks/cuda_resources.py [--markdown]

Each kernel module is compiled with Warp's bundled NVRTC (`wp.compile_aot_module`, as
tests/test_cuda_codegen.py does), `cuobjdump --dump-resource-usage` reads the cubin, and the theoretical
occupancy at Warp's default block of 256 threads follows from the sm_90 limits below (the CUDA occupancy
calculator's rules: registers are allocated per warp in units of 256, blocks are resident whole).
Writes benchmarks/results/cuda-resources-sm90.json.
"""

from __future__ import annotations

import argparse
import datetime
import importlib
import json
import math
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import warp as wp

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))
sys.path.insert(0, str(HERE.parent / "tests"))

ARCH = 90
# sm_90 per-multiprocessor limits (CUDA C++ Programming Guide, compute capability 9.0).
SM90 = {"registers": 65536, "register_unit_per_warp": 256, "max_warps": 64, "max_blocks": 32, "warp": 32,
        "shared_bytes": 228 * 1024, "multiprocessors_h100_sxm": 132}
BLOCK = 256  # wp.launch's default block_dim (rmib sets no other)


def parse_resource_usage(text: str) -> dict:
    """{kernel: {"REG": .., "STACK": .., "SHARED": .., "LOCAL": ..}} from cuobjdump --dump-resource-usage;
    Warp's `_<hash>_cuda_kernel_forward` suffix is dropped."""
    out, name = {}, None
    for line in text.splitlines():
        m = re.match(r"\s*Function (\S+):", line)
        if m:
            name = re.sub(r"_[0-9a-f]{8}_cuda_kernel_forward$", "", m.group(1))
            continue
        if name and "REG:" in line:
            fields = dict(re.findall(r"(REG|STACK|SHARED|LOCAL):(\d+)", line))
            out[name] = {k: int(v) for k, v in fields.items()}
            name = None
    return out


def occupancy(registers: int, shared: int = 0, block: int = BLOCK, limits: dict = SM90) -> dict:
    """Resident blocks per multiprocessor and the theoretical occupancy (warps resident / max warps)."""
    warps_per_block = math.ceil(block / limits["warp"])
    unit = limits["register_unit_per_warp"]
    regs_per_warp = math.ceil(max(registers, 1) * limits["warp"] / unit) * unit
    by_regs = (limits["registers"] // regs_per_warp) // warps_per_block
    by_warps = limits["max_warps"] // warps_per_block
    by_shared = limits["shared_bytes"] // shared if shared else limits["max_blocks"]
    bounds = {"registers": by_regs, "threads": by_warps, "shared memory": by_shared, "blocks": limits["max_blocks"]}
    blocks = min(bounds.values())
    share = blocks * warps_per_block / limits["max_warps"]
    limiter = "-" if share == 1.0 else " and ".join(k for k, v in bounds.items() if v == blocks)
    return {"blocks_per_sm": blocks, "occupancy": share, "limited_by": limiter}


def find_cuobjdump() -> str | None:
    found = shutil.which("cuobjdump")
    if found:
        return found
    try:
        nvidia = importlib.import_module("nvidia")
    except ImportError:
        return None
    for root in nvidia.__path__:
        for candidate in Path(root).glob("cu*/bin/cuobjdump"):
            return str(candidate)
    return None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--markdown", action="store_true", help="print the table as markdown")
    ap.add_argument("--results-dir", type=Path, default=HERE / "results")
    args = ap.parse_args()
    tool = find_cuobjdump()
    if tool is None:
        sys.exit("cuobjdump not found: pip install nvidia-cuda-cuobjdump (or put CUDA's bin on PATH)")
    wp.config.quiet = True
    wp.init()
    if ARCH not in (wp.get_cuda_supported_archs() or []):
        sys.exit(f"this Warp build has no NVRTC for sm_{ARCH}")
    from test_cuda_codegen import KERNEL_MODULES

    kernels = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in KERNEL_MODULES:
            folder = Path(tmp) / name
            wp.compile_aot_module(importlib.import_module(name), arch=ARCH, module_dir=folder)
            for cubin in folder.glob(f"*.sm{ARCH}.cubin"):
                text = subprocess.run([tool, "--dump-resource-usage", str(cubin)], check=True,
                                      capture_output=True, text=True).stdout
                for kernel, usage in parse_resource_usage(text).items():
                    kernels[kernel] = {"module": name, **usage, **occupancy(usage["REG"], usage["SHARED"])}
    version = subprocess.run([tool, "--version"], capture_output=True, text=True).stdout.strip().splitlines()
    result = {"date_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
              "warp": wp.config.version, "arch": f"sm_{ARCH}", "block_dim": BLOCK, "limits": SM90,
              "cuobjdump": version[-1] if version else tool, "kernels": kernels}
    target = args.results_dir / f"cuda-resources-sm{ARCH}.json"
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp_target = target.with_suffix(".json.tmp")
    tmp_target.write_text(json.dumps(result, indent=1) + "\n")
    tmp_target.replace(target)

    rows = sorted(kernels.items(), key=lambda kv: (kv[1]["module"], kv[0]))
    if args.markdown:
        print("| kernel | module | registers | stack [B] | local [B] | blocks/SM | occupancy | limited by |")
        print("|---|---|---:|---:|---:|---:|---:|---|")
        for k, r in rows:
            print(f"| `{k}` | {r['module']} | {r['REG']} | {r['STACK']} | {r['LOCAL']} | {r['blocks_per_sm']} | "
                  f"{100 * r['occupancy']:.1f} % | {r['limited_by']} |")
    else:
        for k, r in rows:
            print(f"{k:42s} {r['REG']:4d} regs  stack {r['STACK']:4d}  local {r['LOCAL']:4d}  "
                  f"{r['blocks_per_sm']} blocks/SM  {100 * r['occupancy']:5.1f} % ({r['limited_by']})")
    print(f"wrote {target}")


if __name__ == "__main__":
    main()
