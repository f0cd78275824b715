"""Command authority: the driver obeys ballast commands from one source (issue 10). No ROS in
here: the node gives it the publishers of each command topic from the ROS graph.

Rules (judged per command, with the topic's publishers as fully qualified node names):
- The source of a command is ``BallastCommand.source`` when set; for a command without
  one (an older controller, or the std_msgs set-points of the actuator-level interface,
  which carry no source) it is the topic's only publisher; with several publishers and no
  source it is unknown. rclpy's message info carries no publisher GID in Jazzy, so a
  claimed source is checked against the graph: it must be a publisher of the topic.
- The first acceptable command's source becomes the **owner**; commands from any other
  source (a second publisher) are refused, counted and reported, on every command topic
  (ballast/command, ballast/percent_command, ballast/water_mass_setpoint).
- ``MODE_EMERGENCY_SURFACE`` is obeyed from anyone; from a source that is not the owner it
  is an ``emergency_surface`` the driver latches (the owner's next command must not undo
  it) until an operator clears it.
- Ownership is released when the owner's commands go stale or it leaves the graph, so a
  respawned controller (or another) takes over with its next command.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

ACCEPTED = ""
NOT_A_PUBLISHER = "not_a_publisher"   # the claimed source does not publish the topic
AMBIGUOUS = "ambiguous_source"        # no source given and several publishers
NOT_OWNER = "not_owner"               # a second publisher while another owns the driver


@dataclass(frozen=True)
class Verdict:
    accepted: bool
    source: str                # the resolved source ('' when unknown)
    refusal: str = ACCEPTED    # '' or NOT_A_PUBLISHER / AMBIGUOUS / NOT_OWNER
    from_other: bool = False   # an emergency surface accepted from a non-owner


@dataclass
class AuthorityStatus:
    owner: str = ""
    owner_since_s: float | None = None
    refused: dict[str, int] = field(default_factory=dict)     # source -> refused commands
    last_refusal: str = ""
    handovers: int = 0                                        # owners after the first
    publishers: dict[str, list[str]] = field(default_factory=dict)   # topic -> publishers


def resolve_source(claimed: str, publishers: Sequence[str]) -> tuple[str, str]:
    """(source, refusal) for a command claiming ``claimed`` on a topic with these
    publishers."""
    if claimed:
        return (claimed, ACCEPTED) if claimed in publishers else (claimed, NOT_A_PUBLISHER)
    if len(publishers) == 1:
        return publishers[0], ACCEPTED
    return "", AMBIGUOUS


class CommandAuthority:
    def __init__(self) -> None:
        self.status = AuthorityStatus()

    @property
    def owner(self) -> str:
        return self.status.owner

    def judge(self, topic: str, claimed: str, publishers: Sequence[str], emergency: bool,
              t_s: float) -> Verdict:
        st = self.status
        st.publishers[topic] = sorted(publishers)
        source, refusal = resolve_source(claimed, publishers)
        if emergency:                                  # obeyed from anyone
            if not st.owner and not refusal:           # the first command: its owner
                self._take(source, t_s)
            return Verdict(True, source, ACCEPTED, from_other=source != st.owner)
        if not refusal and st.owner and source != st.owner:
            refusal = NOT_OWNER
        if refusal:
            who = source or "<no source>"
            st.refused[who] = st.refused.get(who, 0) + 1
            st.last_refusal = (f"{who} on {topic}: {refusal}"
                               + (f" (owner {st.owner})" if st.owner else ""))
            return Verdict(False, source, refusal)
        if not st.owner:
            self._take(source, t_s)
        return Verdict(True, source)

    def _take(self, source: str, t_s: float) -> None:
        st = self.status
        if st.owner_since_s is not None:
            st.handovers += 1
        st.owner, st.owner_since_s = source, t_s

    def release(self) -> str:
        """Give up the owner (its commands went stale); returns who it was."""
        owner, self.status.owner = self.status.owner, ""
        return owner

    def owner_gone(self, publishers_by_topic: dict[str, Sequence[str]]) -> bool:
        """True (and released) when the owner publishes none of the command topics."""
        owner = self.status.owner
        if owner and not any(owner in p for p in publishers_by_topic.values()):
            self.release()
            return True
        return False

    def second_publishers(self) -> list[str]:
        """Publishers of the command topics other than the owner (reported)."""
        owner = self.status.owner
        names = {p for ps in self.status.publishers.values() for p in ps}
        return sorted(n for n in names if n != owner)
