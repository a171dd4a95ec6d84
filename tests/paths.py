"""Paths the tests share."""

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SPEC = ROOT / "specs" / "pick_and_place.yaml"
#: A supervisor whose state that asks the surgeon is not called UI (report and risk tests).
ASKING = ROOT / "tests" / "asking.yaml"
#: The examples of composed specs (components, environment models, variables).
EXAMPLES = ROOT / "specs" / "examples"
#: Two arms, one supervisor each, and a coordinator of the grasp zone.
TWO_ARMS = ROOT / "specs" / "two_arms.yaml"
