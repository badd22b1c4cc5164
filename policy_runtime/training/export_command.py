"""Copy a trained checkpoint for shipping, maybe stored in float16 (``navstudy policy export``).

A multimodal policy's ResNet-18 alone is 11 million parameters, 45 MB in float32: over what a
repository should carry. Stored in float16 it is half that, and ``load_checkpoint`` casts the
weights back to float32 on load (differences of about 1e-4 in the outputs). The copy's metadata
says where it came from (the source's sha256) and how it is stored.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("source", type=Path, help="a checkpoint written by `navstudy train`")
    parser.add_argument("target", type=Path, help="the file to write")
    parser.add_argument("--half", action="store_true", help="store the weights in float16")


def run(args: argparse.Namespace) -> int:
    from policy_runtime.model import CheckpointError, load_checkpoint, save_checkpoint

    try:
        policy, info = load_checkpoint(args.source)
    except CheckpointError as exc:
        print(f"navstudy policy export: {exc}", file=sys.stderr)
        return 2
    metadata = {
        **info.metadata,
        "exported_from_sha256": info.sha256,
        "storage_dtype": "float16" if args.half else "float32",
    }
    sha256 = save_checkpoint(args.target, policy.half() if args.half else policy, metadata)
    size_mb = args.target.stat().st_size / 1e6
    print(f"{args.target}: {info.modality}, {size_mb:.1f} MB, sha256 {sha256}")
    return 0
