"""The torso IMU's error model: what a MEMS gyro and accelerometer add to MuJoCo's noiseless readings.

Per axis, for a sample taken every ``dt`` seconds (the continuous-time model discretised as usual):

```
gyro  = omega + b_g + n_g,   n_g ~ N(0, (N_g / sqrt(dt))^2),   b_g(k+1) = b_g(k) + N(0, (K_g sqrt(dt))^2)
accel = f     + b_a + n_a,   n_a ~ N(0, (N_a / sqrt(dt))^2)    (b_a constant)
```

``omega`` is the IMU frame's angular velocity and ``f`` the specific force (acceleration minus
gravity) in the IMU frame; ``N`` are noise densities, ``K_g`` the gyro's bias random walk and the
turn-on biases ``b_g(0) ~ N(0, sigma_g^2)``, ``b_a ~ N(0, sigma_a^2)`` are drawn once from the seed.
Defaults are those of a good MEMS unit (Bosch BMI088 class: gyro 0.014 deg/s/sqrt(Hz), accelerometer
about 200 ug/sqrt(Hz)), with turn-on biases of 0.3 deg/s and 0.05 m/s^2.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class ImuNoise:
    """The error model's parameters (SI units); all zero = the ideal sensor."""

    gyro_density: float = field(default=2.4e-4, metadata={"help": "gyro white noise density, rad/s/sqrt(Hz)"})
    gyro_bias: float = field(default=5e-3, metadata={"help": "gyro turn-on bias sigma per axis, rad/s"})
    gyro_walk: float = field(default=2e-5, metadata={"help": "gyro bias random walk, rad/s/sqrt(s)"})
    accel_density: float = field(default=2e-3, metadata={"help": "accelerometer white noise density, m/s^2/sqrt(Hz)"})
    accel_bias: float = field(default=0.05, metadata={"help": "accelerometer bias sigma per axis, m/s^2"})
    imu_seed: int = field(default=0, metadata={"help": "random seed of the IMU noise and biases"})

    def __post_init__(self) -> None:
        values = (self.gyro_density, self.gyro_bias, self.gyro_walk, self.accel_density, self.accel_bias)
        if min(values) < 0 or not all(np.isfinite(values)):
            raise ValueError("IMU noise parameters must be finite and >= 0")


@dataclass(frozen=True, eq=False)
class ImuBias:
    """The sensor's current biases (gyro rad/s, accelerometer m/s^2), IMU frame."""

    gyro: np.ndarray
    accel: np.ndarray


def initial_bias(noise: ImuNoise, rng: np.random.Generator) -> ImuBias:
    """Turn-on biases drawn from the model."""
    return ImuBias(rng.normal(0.0, noise.gyro_bias, 3), rng.normal(0.0, noise.accel_bias, 3))


def corrupt(noise: ImuNoise, bias: ImuBias, gyro: np.ndarray, accel: np.ndarray, dt: float,
            rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, ImuBias]:
    """Measured (gyro, accel) from the true ones, and the biases after this sample (module doc)."""
    if not dt > 0:
        raise ValueError(f"IMU sample interval must be positive, got {dt}")
    g = np.asarray(gyro, float) + bias.gyro + rng.normal(0.0, noise.gyro_density / np.sqrt(dt), 3)
    a = np.asarray(accel, float) + bias.accel + rng.normal(0.0, noise.accel_density / np.sqrt(dt), 3)
    walked = ImuBias(bias.gyro + rng.normal(0.0, noise.gyro_walk * np.sqrt(dt), 3), bias.accel)
    return g, a, walked


class ImuSensor:
    """The error model with its state (random generator, biases) for one sensor; one thread."""

    def __init__(self, noise: ImuNoise) -> None:
        self.noise = noise
        self.rng = np.random.default_rng(noise.imu_seed)
        self.bias = initial_bias(noise, self.rng)

    def sample(self, gyro: np.ndarray, accel: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        g, a, self.bias = corrupt(self.noise, self.bias, gyro, accel, dt, self.rng)
        return g, a
