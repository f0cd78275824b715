"""Hardware in the loop without hardware: the plant's Uno stage backed by the compiled
firmware running in simavr (vbs_uno.simavr.SimavrBoard).

The plant node (vbs_sim.nodes.plant_node.PlantNode) calls the same methods
(vbs_sim.uno_stage.UnoStage) on this as on its sibling vbs_sim.simulated_uno.SimulatedUno,
but the data path is the real one:

    driver (serial backend) --pty--> firmware in simavr --pins--> HilUno --> Plant
    Plant --sensor voltage, flow--> HilUno --A0, D2--> firmware --telemetry--> driver

- pins -> plant (`actuator_command`): the pump runs at the duty of its latest run on D5
  (OCR0B) x the firmware's pump supply (vbs_uno.board.PUMP_SUPPLY_MV), in the direction D7
  (HIGH fill, LOW drain) had during it; valves from D8 (fill) and D9 (drain); the failsafe flag
  from the D13 LED. The plant advances a co-simulation tick at a time (hil_plant's
  cosim_rate_hz, 50 Hz; it publishes once a telemetry_rate_hz frame), after the tick's wall
  time has passed, in 10 ms pieces, and a firmware pulse can be shorter (a 12 ms valve pulse, both
  edges between two steps): each output's active time is taken from the harness's exact
  counters (`PinTimer`: the valves' high time, the pump's driven time), read fresh at the
  tick's first piece, and the plant has the output on for exactly the time it has not yet
  had (the step split at `next_event_s`): each pulse whole, and never more. The harness keeps
  the latest run's duty and direction after it ends, so a timed pump pulse inside one tick
  has its own. (A pin merely seen high used to stay on for the whole frame; later the pump's
  time was its PWM high time / the duty seen at the look, and in one HIL dive the plant's
  pump ran on for up to 17 s after the firmware had stopped it, so that the hold's next
  drain pulses moved their whole valve opening's water, 2.6x.)
- plant -> pins (`sample`): A0 = the transducer's noise-free output (the harness adds the
  profile's transducer noise at every conversion, so the 16x reading dithers as on
  hardware; eq. 8-10 happen in the firmware's ADC and the driver), clipped to the ADC's
  0..5 V input range, times SIMAVR_ADC_SCALE: simavr converts floor(mV 1023 / V_ref) where
  the ATmega328P converts floor(V 1024 / V_ref) (datasheet; the driver's bin-centre
  conversion), which read 1/1024 of the count shallow: 0.05 m at 30 m, 0.08 m at 60 m, held
  by the controller as a true depth error; D2 = hall pulses at |water flow| x the profile's pulses per litre (the
  rotor stalls below its minimum flow), the flow averaged over the last tick so that the
  pulses add up to the volume that moved (the firmware sees it a tick, 1/cosim_rate_hz,
  late; with the tick a 10 Hz frame, as before, the count lagged a 48 g/s drain by ~5 g and
  the controller's buoyancy bias took it in, 5-7 g wrong when the drain stopped).
- Commands do not come on topics in this mode (the driver talks to the firmware over the
  pty), so `command_pump` / `command_valves` do nothing, and the plant does not publish
  `uno/telemetry` (`publishes_telemetry = False`): the driver publishes what it receives.

No rclpy here; vbs_drivers.nodes.hil_plant_node adapts it to ROS.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

from vbs_sim.plant import ActuatorCommand, Plant
from vbs_sim.profile import VehicleProfile
from vbs_sim.sensors import LPM_PER_M3PS, M3_PER_LITRE
from vbs_sim.uno_stage import UnoStage
from vbs_uno.board import ADC_MAX_COUNT, ADC_REFERENCE_MV, PUMP_SUPPLY_MV
from vbs_uno.simavr import EmulatorError, PinState, SimavrBoard

MV_PER_V = 1000.0
MS_PER_S = 1000.0
# A0 voltage that simavr's converter, floor(mV * 1023 / V_ref), turns into the ATmega328P's
# floor(V * 1024 / V_ref) (module doc)
SIMAVR_ADC_SCALE = (ADC_MAX_COUNT + 1.0) / ADC_MAX_COUNT


@dataclass(frozen=True)
class BridgeConfig:
    """How the plant's quantities map onto the emulated board's pins."""

    pulses_per_m3: float                            # hall sensor pulses per m^3 of water
    min_flow_m3ps: float = 0.0                      # [m^3/s] rotor stalls below this
    pump_supply_v: float = PUMP_SUPPLY_MV / MV_PER_V  # [V] battery behind the PWM driver
    adc_max_v: float = ADC_REFERENCE_MV / MV_PER_V    # [V] top of the A0 input range
    timing_window_s: float = 10.0                   # [s, wall] window of the sim/wall ratio
    adc_noise_std_v: float = 0.0                    # [V] per-conversion noise on A0 (1 sigma)

    def __post_init__(self):
        if not self.pulses_per_m3 > 0.0:
            raise ValueError(f"pulses_per_m3 = {self.pulses_per_m3}: must be > 0 "
                             "(profile sensor.flow.pulses_per_litre)")
        if not self.min_flow_m3ps >= 0.0:
            raise ValueError(f"min_flow_m3ps = {self.min_flow_m3ps}: must be >= 0")
        if not self.pump_supply_v > 0.0:
            raise ValueError(f"pump_supply_v = {self.pump_supply_v} V: must be > 0")
        if not self.timing_window_s > 0.0:
            raise ValueError(f"timing_window_s = {self.timing_window_s} s: must be > 0")
        if not self.adc_noise_std_v >= 0.0:
            raise ValueError(f"adc_noise_std_v = {self.adc_noise_std_v} V: must be >= 0 "
                             "(profile sensor.transducer.noise_std_v)")

    @classmethod
    def from_profile(cls, profile: VehicleProfile, **overrides) -> BridgeConfig:
        flow = profile.sensor.flow
        values = dict(pulses_per_m3=flow.pulses_per_litre / M3_PER_LITRE,
                      min_flow_m3ps=flow.min_flow_lpm / LPM_PER_M3PS,
                      adc_noise_std_v=profile.sensor.transducer.noise_std_v)
        values.update(overrides)
        return cls(**values)


def actuator_command_from_pins(pins: PinState, pump_supply_v: float,
                               pump_on: bool | None = None) -> ActuatorCommand:
    """What the board's output pins make the plant's actuators do. `pump_on`: does the pump
    run in the plant's step (HilUno's PinTimer says; default: D5 is driven now); it runs at
    the duty and D7 level of its latest run, which the harness keeps after the run ends."""
    if pump_on is None:
        pump_on = pins.pump_duty > 0.0
    running = pump_on and pins.pump_run_duty > 0.0
    return ActuatorCommand(
        pump_voltage_v=pins.pump_run_duty * pump_supply_v if running else 0.0,
        pump_direction=(1 if pins.pump_run_dir_high else -1) if running else 0,
        fill_valve_open=pins.fill_open, drain_valve_open=pins.drain_open,
        release_drop_weight=pins.drop_weight)


class PinTimer:
    """One output's active time, given to the plant in full and never more.

    `total_s` is the output's exact active time since the first look (the harness's counter,
    which includes a phase under way). The plant has the output on while it has had less
    than `total_s` (`owed_s` > 0: a pulse both of whose edges fell between two looks, or the
    part of a long opening the counter has shown so far), for that difference and no longer:
    the plant gets every pulse's whole length, at most a tick late (the tick it advances
    after the fact)."""

    def __init__(self):
        self.total_s = 0.0
        self.applied_s = 0.0
        self._counter: float | None = None      # the harness counter at the last update
        self._on_since: float | None = None     # [s, plant] the output on since

    def update(self, counter_s: float) -> None:
        """The harness's active-time counter [s]; a counter below the last one is an older
        state line (the counters only grow) and changes nothing."""
        if self._counter is not None:
            if counter_s < self._counter:
                return
            self.total_s += counter_s - self._counter
        else:
            self.total_s = self.applied_s = 0.0   # count from the first look on
        self._counter = counter_s

    @property
    def owed_s(self) -> float:
        return self.total_s - self.applied_s

    def command(self, t_s: float) -> bool:
        """Is the output on for the plant step from t_s? Accounts the previous step."""
        if self._on_since is not None:
            self.applied_s += t_s - self._on_since
            self._on_since = None
        on = self.owed_s > 1e-6
        if on:
            self._on_since = t_s
        return on

    def next_event_s(self, t_s: float) -> float:
        """[s] when the owed time is paid (the step ends there)."""
        if self.owed_s > 1e-6:
            return t_s + self.owed_s
        return math.inf


def flow_pulse_rate_hz(volume_change_m3: float, dt_s: float, config: BridgeConfig) -> float:
    """[pulses/s] hall sensor rate for the water that moved in dt (either direction)."""
    if dt_s <= 0.0:
        return 0.0
    flow_m3ps = abs(volume_change_m3) / dt_s
    if flow_m3ps < config.min_flow_m3ps:
        return 0.0                                   # rotor stalled below its threshold
    return flow_m3ps * config.pulses_per_m3


def adc_input_v(sensor_v: float, config: BridgeConfig) -> float:
    """[V] what reaches A0: the transducer output within the ADC's input range."""
    return min(max(sensor_v, 0.0), config.adc_max_v)


class RealTimeMonitor:
    """Does the emulator keep wall time? Pairs of (wall, simulated) seconds give the overall
    sim/wall ratio, the ratio over the last `window_s` and the worst such window ratio."""

    def __init__(self, window_s: float):
        self.window_s = window_s
        self._first: tuple[float, float] | None = None
        self._last: tuple[float, float] | None = None
        self._window: deque[tuple[float, float]] = deque()
        self.min_window_ratio = math.nan

    def add(self, wall_s: float, sim_s: float) -> None:
        if self._first is None:
            self._first = (wall_s, sim_s)
        self._last = (wall_s, sim_s)
        self._window.append((wall_s, sim_s))
        while len(self._window) > 2 and wall_s - self._window[1][0] >= self.window_s:
            self._window.popleft()
        w0, s0 = self._window[0]
        if wall_s - w0 >= self.window_s:
            ratio = (sim_s - s0) / (wall_s - w0)
            if not ratio >= self.min_window_ratio:    # also replaces the initial NaN
                self.min_window_ratio = ratio

    @staticmethod
    def _ratio(a: tuple[float, float] | None, b: tuple[float, float] | None) -> float:
        if a is None or b is None or b[0] <= a[0]:
            return math.nan
        return (b[1] - a[1]) / (b[0] - a[0])

    @property
    def ratio(self) -> float:
        """Simulated seconds per wall second since the first sample (1 = real time)."""
        return self._ratio(self._first, self._last)

    @property
    def window_ratio(self) -> float:
        return self._ratio(self._window[0] if self._window else None, self._last)

    @property
    def wall_s(self) -> float:
        return self._last[0] - self._first[0] if self._first and self._last else 0.0


class HilUno(UnoStage):
    """The plant's Uno stage on a running SimavrBoard (sibling of vbs_sim's SimulatedUno)."""

    publishes_telemetry = False   # the driver gets the firmware's telemetry over serial
    # the count of refused commands lives in the firmware (its telemetry, read by the
    # driver); the pins do not show it
    rejected_commands = -1

    def __init__(self, board: SimavrBoard, config: BridgeConfig, wall_clock):
        if board.proc is None:
            raise EmulatorError("HilUno needs a started SimavrBoard")
        self.board = board
        self.cfg = config
        self._wall = wall_clock            # () -> [s] monotonic wall time
        self.timing = RealTimeMonitor(config.timing_window_s)
        self._last_volume_m3: float | None = None
        self.flow_rate_hz = 0.0
        self.adc0_v = 0.0
        self.pins: PinState | None = None
        self.booted = False
        self.fill, self.drain, self.pump = PinTimer(), PinTimer(), PinTimer()
        self._tick_started = False           # the tick's first actuator_command came
        board.set_adc0_noise(config.adc_noise_std_v * SIMAVR_ADC_SCALE)

    def boot(self) -> None:
        """Release the firmware (the harness starts paused); time it from here on."""
        self.board.run()
        self.booted = True

    # --- commands: not on topics in HIL (the driver writes to the firmware's UART) ---------
    def command_pump(self, direction: int, voltage_v: float, t_s: float,
                     pulse_ms: int = 0) -> bool:
        return False

    def command_valves(self, fill_open: bool, drain_open: bool, t_s: float,
                       pulse_ms: int = 0) -> bool:
        return False

    # --- pins -> plant -----------------------------------------------------------------------
    def _pins(self) -> PinState:
        state = self.board.last_state   # updated by every state line (changes included)
        return state if state is not None else self.board.pin_state()

    def actuator_command(self, t_s: float) -> ActuatorCommand:
        # the tick's first piece: the counters as they stand now, at the end of the wall
        # time the tick advances over (PinTimer); later pieces: the latest state line
        fresh = not self._tick_started
        self._tick_started = True
        self.pins = pins = self.board.pin_state() if fresh else self._pins()
        self.fill.update(pins.fill_high_us / 1e6)
        self.drain.update(pins.drain_high_us / 1e6)
        self.pump.update(pins.pump_on_us / 1e6)
        command = actuator_command_from_pins(pins, self.cfg.pump_supply_v,
                                             pump_on=self.pump.command(t_s))
        # valves: each pulse whole (PinTimer), the drop weight as D4 says (HIGH: release)
        return replace(command, fill_valve_open=self.fill.command(t_s),
                       drain_valve_open=self.drain.command(t_s))

    def next_event_s(self, t_s: float) -> float:
        return min(timer.next_event_s(t_s) for timer in (self.fill, self.drain, self.pump))

    @property
    def failsafe_active(self) -> bool:
        pins = self.pins or self.board.last_state
        return bool(pins and pins.led)

    # --- plant -> pins -----------------------------------------------------------------------
    def sample(self, plant: Plant, dt_s: float) -> None:
        """Put the tick's transducer voltage on A0 and its water flow on D2; read the pins
        back (a fresh state line) and time the emulator against the wall clock."""
        s = plant.state
        self.adc0_v = adc_input_v(plant.transducer.ideal_voltage_v(s.sea_pressure_pa), self.cfg)
        self.board.set_adc0_voltage(min(self.adc0_v * SIMAVR_ADC_SCALE, self.cfg.adc_max_v))
        volume = s.water_volume_m3
        change = 0.0 if self._last_volume_m3 is None else volume - self._last_volume_m3
        self._last_volume_m3 = volume
        rate = flow_pulse_rate_hz(change, dt_s, self.cfg)
        if rate != self.flow_rate_hz:
            self.board.set_flow_rate_hz(rate)
            self.flow_rate_hz = rate
        self.pins = self.board.pin_state()
        self._tick_started = False
        if self.booted:
            self.timing.add(self._wall(), self.pins.t_ms / MS_PER_S)

    def telemetry_fields(self, plant: Plant) -> dict:
        raise RuntimeError("HilUno: the firmware sends the telemetry over its serial "
                           "port (publishes_telemetry is False); the plant must not publish it")
