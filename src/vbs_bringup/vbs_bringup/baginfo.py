"""``python -m vbs_bringup.baginfo <bag>``: what ``ros2 bag info`` prints, without ROS.

Exit status 0, or 1 when the bag is damaged (then ``--recover`` reads what is left)."""
from __future__ import annotations

import argparse
import sys

from vbs_bringup.bag.info import bag_info, format_info
from vbs_bringup.bag.reader import BagDamagedError, BagError


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m vbs_bringup.baginfo", description=__doc__)
    ap.add_argument("bag", help="bag folder, .mcap file, or run folder holding one bag")
    ap.add_argument("--recover", action="store_true",
                    help="read the completed chunks of a truncated/damaged bag")
    args = ap.parse_args(argv)
    try:
        print(format_info(bag_info(args.bag, recover=args.recover)))
    except BagError as exc:
        print(f"baginfo: {exc}", file=sys.stderr)
        if isinstance(exc, BagDamagedError) and not args.recover:
            print("baginfo: run with --recover to read the completed part", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
