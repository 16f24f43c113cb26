#!/usr/bin/env python3
"""
Regenerate the sample bags in bags/ and their reference outputs.

    python scripts/make_sample_bags.py               # bags, then references
    python scripts/make_sample_bags.py --references  # references only (after new weights)
"""

from pathlib import Path
import sys

from dr_stereo_ros.replay.samples import main

if __name__ == '__main__':
    sys.exit(main(bags_dir=Path(__file__).resolve().parent.parent / 'bags'))
