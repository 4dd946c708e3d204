# Builds every plant FMU (FMI 3.0 and FMI 2.0 co-simulation from the same model core) into build/fmus/fmi<N>/.
cmake_minimum_required(VERSION 3.16)
project(contact_rig_fmus C)

set(FMU_OUTPUT_DIR "${CMAKE_CURRENT_SOURCE_DIR}/../build/fmus" CACHE PATH "where the .fmu archives are written")
include(cmake/AddFmu.cmake)

add_fmu(${CMAKE_CURRENT_SOURCE_DIR}/tendril IDENTIFIER Tendril
        SOURCES model.c HEADERS model_config.h PHYSICS cc_section contact pulse site)
add_fmu(${CMAKE_CURRENT_SOURCE_DIR}/octarm IDENTIFIER OctArm
        SOURCES model.c HEADERS model_config.h PHYSICS cc_section cc_chain linear_solve contact pulse site)
add_fmu(${CMAKE_CURRENT_SOURCE_DIR}/arm IDENTIFIER Arm
        SOURCES model.c HEADERS model_config.h PHYSICS serial_chain linear_solve link_surface skin contact pulse site)
