"""The compiled parts, built by every install (`pip install -e .`, `./dev`): setuptools builds them with the
compiler and flags this Python was built with. The rest of the configuration is in pyproject.toml."""
from setuptools import Extension, setup

STRICT = ["-Wall", "-Wextra", "-Werror", "-std=c11", "-O2", "-ffp-contract=off"]

setup(ext_modules=[
    Extension("buscontract._wire", sources=["buscontract/wire/module.c", "buscontract/wire/wire.c",
                                            "buscontract/wire/codec.c", "buscontract/wire/codec_spec.c",
                                            "buscontract/wire/codec_type.c"],
              include_dirs=["buscontract/wire"], extra_compile_args=STRICT),
    Extension("contact._arm_chain", sources=["contact/kernel/arm_chain_module.c", "contact/kernel/arm_chain.c"],
              include_dirs=["contact/kernel"], extra_compile_args=STRICT, libraries=["m"]),
    Extension("harness._blf", sources=["harness/kernel/blfmodule.c", "harness/kernel/blf.c"],
              include_dirs=["harness/kernel"], extra_compile_args=STRICT, libraries=["z"]),
    Extension("harness._kernel", sources=["harness/kernel/kernelmodule.c", "harness/kernel/plant_step.c",
                                          "harness/kernel/bus_type.c", "harness/kernel/bus.c", "harness/kernel/blf.c",
                                          "harness/kernel/plant_side_type.c", "harness/kernel/sensor_chain.c",
                                          "harness/kernel/random_stream.c", "harness/kernel/publisher.c",
                                          "harness/kernel/receiver.c",
                                          "buscontract/wire/wire.c", "buscontract/wire/codec.c",
                                          "buscontract/wire/codec_spec.c"],
              include_dirs=["harness/kernel", "buscontract/wire"], extra_compile_args=STRICT, libraries=["z"]),
])
