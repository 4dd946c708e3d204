# The Probe test robot: built from outside fmus/ with the rig's shared FMI layer (fmus/cmake/AddFmu.cmake), as
# any robot defined elsewhere would be; `harness.fmus.build_project` configures and builds it.
cmake_minimum_required(VERSION 3.16)
project(probe_fmu C)

include(${CMAKE_CURRENT_SOURCE_DIR}/../../../../fmus/cmake/AddFmu.cmake)

add_fmu(${CMAKE_CURRENT_SOURCE_DIR} IDENTIFIER Probe
        SOURCES model.c HEADERS model_config.h PHYSICS contact pulse site)
