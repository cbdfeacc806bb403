"""Mixed-traffic scenarios: strings of ``H`` (human, SUMO IDM) and ``A`` (autonomous) per follower.

The first letter is the first follower (right behind the platoon head). A scenario has 3 or 4 followers and at
least one ``A``; ``all`` expands to the 7 (3 followers) or 15 (4 followers) mixed scenarios.
"""

from __future__ import annotations

import itertools

from akhcfs_sumo.errors import ScenarioError

ALLOWED_FOLLOWERS = (3, 4)
"""follower counts the paper uses (3 for training, 4 for testing)"""


def mixed_scenarios(n_followers: int) -> list[str]:
    """All mixed scenarios with ``n_followers`` followers (at least one AV), in a fixed order (HHHA ... AAAA)."""
    if n_followers not in ALLOWED_FOLLOWERS:
        raise ScenarioError(f"number of followers must be one of {ALLOWED_FOLLOWERS}, got {n_followers}")
    return ["".join(p) for p in itertools.product("HA", repeat=n_followers) if "A" in p]


def parse_scenario(text: str) -> str:
    """Validate one scenario string (case-insensitive) and return it upper-case; ScenarioError otherwise."""
    s = str(text).strip().upper()
    form = "a string of H (human) and A (autonomous), 3 or 4 letters, at least one A (e.g. HAAA), or 'all'"
    if len(s) not in ALLOWED_FOLLOWERS or set(s) - {"H", "A"}:
        raise ScenarioError(f"invalid scenario {text!r}: expected {form}")
    if "A" not in s:
        raise ScenarioError(f"invalid scenario {text!r}: no autonomous vehicle; expected {form}")
    return s


def expand_scenarios(spec: str, n_followers: int = 4) -> list[str]:
    """Expand a comma-separated scenario list; ``all`` / ``all3`` / ``all4`` give every mixed scenario."""
    out: list[str] = []
    for part in str(spec).split(","):
        p = part.strip().lower()
        if p == "all":
            out.extend(mixed_scenarios(n_followers))
        elif p in ("all3", "all4"):
            out.extend(mixed_scenarios(int(p[-1])))
        else:
            out.append(parse_scenario(part))
    if not out:
        raise ScenarioError("no scenario given")
    return list(dict.fromkeys(out))
