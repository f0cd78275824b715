"""Driver of the VBS: limits and interlocks, sensor conversion, sim and serial (Arduino Uno) backends, firmware and its emulator harness."""
