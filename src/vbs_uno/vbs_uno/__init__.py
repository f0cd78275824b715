"""The Arduino Uno unit of the VBS: its firmware, the contract of that firmware (board facts, line protocol, frames, codec, C header) and the simavr harness that runs it. Standard library only."""
