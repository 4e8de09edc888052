"""Cost of incident waves (water.waves) on the whole step.

    python benchmarks/bench_waves.py [--device cpu] [--steps 2000] [--repeats 3]

The `sphere_bow` preset's quick variant (benchmarks/option_cost.py) in calm water and in two superposed
waves (0.05 m at 50 m, 0.02 m at 20 m oblique: a quarter of the amplitude that breaks the ice, so that both
variants break it alike; the swell of the ice-covered sea): each particle then evaluates the waves' surface, orbital
velocity and slope where the water's force is computed (and again for the form drag of a particle with
faces); in the same waves decaying into the ice (attenuation 0.02 1/m: one exp per wave and particle
more); and in an irregular sea of 32 components (JONSWAP H_s = 0.1 m, T_p = 6 s: each component a wave).
The numbers are in benchmarks/RESULTS.md.
"""

from option_cost import compare

SEA = "water.wave_spectrum={significant_height=0.1, peak_period=6.0, components=32}"
WAVES = "water.waves=[{amplitude=0.05, wavelength=50.0}, {amplitude=0.02, wavelength=20.0, direction_deg=40.0}]"

if __name__ == "__main__":
    compare({"calm": [], "two waves": [WAVES, "water.wave_ramp_time=0.5"],
             "two waves, decaying": [WAVES.replace("}", ", attenuation=0.02}"), "water.wave_ramp_time=0.5"],
             "JONSWAP sea, 32 components": [SEA, "water.wave_ramp_time=0.5"]},
            __doc__.splitlines()[0])
