"""The ATI Axia80 through pynetft 2.1.3 (Net F/T RDT over UDP port 49152): one stream from connect
to close, zeroed on the host for each press, averaged samples, and a deadline on the first
sample and every one after it.

Forces are in newtons (the client converts counts with the sensor's counts per unit, read from its
netftapi2.xml or given in the config); `press_force` is the force along the configured axis with
the sign that makes pressing positive.
"""

from __future__ import annotations

import contextlib
import time

import numpy as np

from ...config.rig_hardware import ForceSensorConfig
from ...errors import HardwareError
from . import sdk

RATE_WINDOW = 0.2  # s of received samples the reported stream rate is measured over
AXES = {"x": 0, "y": 1, "z": 2}
SIGN_FLOOR = 0.5  # N: a reading this strong has a direction to trust (the Axia80's noise is ~0.05 N)


class Axia80:
    """A streaming connection to the sensor; HardwareError (naming it and what to check) when it
    cannot start, sends no sample within `cfg.timeout`, or faults."""

    def __init__(self, cfg: ForceSensorConfig) -> None:
        self._netft = netft = sdk.netft()
        self.cfg = cfg
        self.where = f"force sensor {cfg.host}:{cfg.rdt_port}"
        calibration = None
        if cfg.counts_per_force is not None:
            units = netft.ForceUnit.NEWTON, netft.TorqueUnit.NEWTON_METER
            calibration = netft.Calibration(cfg.counts_per_force, cfg.counts_per_torque, *units)
        config = netft.Config(
            sensor_host=cfg.host,
            rdt_port=cfg.rdt_port,
            http_port=cfg.http_port,
            # The client faults for good (FAIL_STOP) on a gap in the stream longer than this: the
            # config's deadline for each sample, not the SDK's 0.1 s, which a busy host can miss.
            receive_timeout=cfg.timeout,
            configuration_connect_timeout=cfg.timeout,
            configuration_timeout=cfg.timeout,
            recovery_policy=netft.RecoveryPolicy.FAIL_STOP,
            calibration_override=calibration,
        )
        try:
            self._client = netft.Client(config)
            self._client.start()
        except netft.NetFTError as exc:
            raise HardwareError(
                f"{self.where}: cannot start streaming ({type(exc).__name__}: {exc}); check its address, "
                f"power, and that its web page http://{cfg.host}:{cfg.http_port}/ answers"
            ) from None
        if not self._client.wait_for_first_sample(cfg.timeout):
            health = self._client.health()
            self.close()
            raise HardwareError(
                f"{self.where}: no sample within {cfg.timeout:g} s ({health.state.value}"
                f"{': ' + health.last_error if health.last_error else ''}); check its power and address, "
                "and that RDT output is enabled on its web page"
            )
        self._samples = self._client.samples(cfg.timeout)
        self._zero = np.zeros(6)

    def _next(self):
        try:
            return next(self._samples)
        except TimeoutError:
            raise HardwareError(
                f"{self.where}: no sample for {self.cfg.timeout:g} s; the sensor went silent (check its "
                "cable and power)"
            ) from None
        except self._netft.NetFTError as exc:
            raise HardwareError(f"{self.where}: {type(exc).__name__} ({exc}); check the sensor") from None
        except StopIteration:
            raise HardwareError(f"{self.where}: the stream stopped; reconnect the sensor") from None

    def bias(self) -> None:
        """Zero the readings with nothing touching the indenter: the mean of `cfg.samples` samples
        at rest is subtracted from every reading after."""
        # On the host, not the sensor's own bias command: pynetft's bias() restarts the stream, the
        # sensor numbers a restarted stream from rdt_sequence 1 again, and a record of the running
        # stream still on its way resets pynetft's count to its number, so pynetft drops the new
        # records as out of order until they pass it; a stream that ran longer than the sample
        # timeout then reads as a silent sensor. The host's zero needs no restart and no command,
        # and is averaged over many samples.
        self._next()  # the one sample the queue holds may have arrived while the arm still moved
        self._zero = np.zeros(6)
        self._zero = self.wrench()

    def wrench(self, samples: int | None = None) -> np.ndarray:
        """Shape (6,): Fx, Fy, Fz (N), Tx, Ty, Tz (N m) less the bias, averaged over `samples`
        (default the config's) consecutive samples."""
        n = samples or self.cfg.samples
        rows = []
        for _ in range(n):
            sample = self._next()
            if sample.status != 0:
                raise HardwareError(
                    f"{self.where}: status 0x{sample.status:08X} (the sensor reports an error); see its "
                    "web page's diagnostics"
                )
            rows.append(sample.wrench)
        return np.mean(np.asarray(rows, dtype=float), axis=0) - self._zero

    def press_force(self) -> float:
        """The averaged force along the press axis (N), positive when pressed. HardwareError when
        it points clearly the other way: the rig file's axis or sign is wrong, and every reading
        would be too."""
        w = self.wrench()
        press, size = float(self.cfg.sign * w[AXES[self.cfg.axis]]), float(np.linalg.norm(w[:3]))
        if size > SIGN_FLOOR and press < -0.5 * size:
            raise HardwareError(
                f"{self.where}: the press reads {press:+.2f} N along {self.cfg.axis} (force.sign "
                f"{self.cfg.sign:+d}); a press reads positive: check force.axis and force.sign in the rig "
                "file"
            )
        return press

    def force_magnitude(self, samples: int | None = None) -> float:
        """The averaged force's magnitude (N), whatever its direction: what the force limit checks,
        so that an axis or sign set wrong in the rig file cannot hide a press."""
        return float(np.linalg.norm(self.wrench(samples)[:3]))

    def rate(self) -> float:
        """The stream's rate (Hz): samples received over `RATE_WINDOW` s of streaming."""
        # pynetft's receive_rate_hz counts the samples of the last second, so it reads low for the
        # first second of a stream, which is when `dough rig check` asks
        first, t0 = self._client.health().received_count, time.monotonic()
        while time.monotonic() - t0 < RATE_WINDOW:
            self._next()
        last, t1 = self._client.health().received_count, time.monotonic()
        return (last - first) / (t1 - t0)

    def describe(self) -> str:
        rate = self.rate()
        health = self._client.health()
        w = self.wrench(min(self.cfg.samples, 10))
        return (
            f"{health.state.value}, {rate:.0f} Hz, "
            f"F ({w[0]:+.2f}, {w[1]:+.2f}, {w[2]:+.2f}) N, "
            f"T ({w[3]:+.3f}, {w[4]:+.3f}, {w[5]:+.3f}) N m"
        )

    def close(self) -> None:
        with contextlib.suppress(Exception):  # closing: nothing left to report to
            self._client.stop()
