# add_fmu(): builds one plant model into FMI 3.0 and FMI 2.0 co-simulation archives behind the shared FMI layer.
# Include it from any CMake project (after project(... C)); the layer and the shared physics are found next to
# this file, so a model folder may live anywhere (fmus/<robot>/, or a test robot in tests/).
#
#   add_fmu(<model folder> IDENTIFIER <name> SOURCES <.c files> HEADERS <.h files> [PHYSICS <module>...])
#
# SOURCES and HEADERS are relative to the model folder (or absolute); PHYSICS names modules of fmus/physics/
# (e.g. contact, cc_section) whose .c and .h are compiled and shipped with the model; the rig-facing interface
# (common/rig_interface.h, shipped with every model) is served by contact, pulse and site. The archives go to
# ${FMU_OUTPUT_DIR}/fmi<N>/<name>.fmu, with their sources and (FMI 3.0) buildDescription.xml inside.
if(NOT CMAKE_C_COMPILER_LOADED)
  message(FATAL_ERROR "AddFmu.cmake needs the C language: call project(<name> C) before including it")
endif()

get_filename_component(FMU_FRAMEWORK_DIR "${CMAKE_CURRENT_LIST_DIR}/.." ABSOLUTE)

set(FMI_HEADERS_DIR "" CACHE PATH "folder holding fmi2Functions.h and fmi3Functions.h (fmpy's c-code folder)")
set(FMU_OUTPUT_DIR "${CMAKE_BINARY_DIR}/fmus" CACHE PATH "where the .fmu archives are written")
if(NOT EXISTS "${FMI_HEADERS_DIR}/fmi3Functions.h" OR NOT EXISTS "${FMI_HEADERS_DIR}/fmi2Functions.h")
  message(FATAL_ERROR "FMI_HEADERS_DIR='${FMI_HEADERS_DIR}' does not hold fmi2Functions.h and fmi3Functions.h")
endif()
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)

# Bit-identical results within one build: no contraction into FMAs, no fast-math.
set(FMU_COMPILE_OPTIONS -Wall -Wextra -Werror -ffp-contract=off -fno-fast-math)

# Extra flags for compiling *and* linking the FMU libraries and the description tool, e.g.
# "-fsanitize=undefined,address" (tests/test_fmu_sanitizers.py). Empty by default; when the cache variable is not
# given (-DFMU_EXTRA_C_FLAGS=...), the environment variable of the same name at the first configure is used.
set(FMU_EXTRA_C_FLAGS "$ENV{FMU_EXTRA_C_FLAGS}" CACHE STRING
    "extra flags for compiling and linking the FMUs (e.g. -fsanitize=undefined,address); empty by default")
separate_arguments(FMU_EXTRA_FLAG_LIST UNIX_COMMAND "${FMU_EXTRA_C_FLAGS}")

if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  set(FMI3_PLATFORM "x86_64-linux")
  set(FMI2_PLATFORM "linux64")
elseif(CMAKE_SYSTEM_PROCESSOR MATCHES "aarch64|arm64")
  set(FMI3_PLATFORM "aarch64-linux")
  set(FMI2_PLATFORM "aarch64-linux")
else()
  message(FATAL_ERROR "unsupported processor ${CMAKE_SYSTEM_PROCESSOR}")
endif()

set(FMU_LAYER_SOURCES ${FMU_FRAMEWORK_DIR}/common/fmu_layer.c ${FMU_FRAMEWORK_DIR}/common/step_loop.c
                      ${FMU_FRAMEWORK_DIR}/common/variables.c)
set(FMU_LAYER_HEADERS ${FMU_FRAMEWORK_DIR}/common/fmu_layer.h ${FMU_FRAMEWORK_DIR}/common/model_api.h
                      ${FMU_FRAMEWORK_DIR}/common/rig_interface.h)

# Absolute paths of `files`, relative ones taken from `base`.
function(_fmu_absolute out base)
  set(result "")
  foreach(file ${ARGN})
    get_filename_component(path "${file}" ABSOLUTE BASE_DIR "${base}")
    list(APPEND result "${path}")
  endforeach()
  set(${out} ${result} PARENT_SCOPE)
endfunction()

function(add_fmu folder)
  cmake_parse_arguments(FMU "" "IDENTIFIER" "SOURCES;HEADERS;PHYSICS" ${ARGN})
  set(id ${FMU_IDENTIFIER})
  get_filename_component(folder "${folder}" ABSOLUTE)
  _fmu_absolute(model_sources "${folder}" ${FMU_SOURCES})
  _fmu_absolute(model_headers "${folder}" ${FMU_HEADERS})
  foreach(module ${FMU_PHYSICS})
    list(APPEND model_sources ${FMU_FRAMEWORK_DIR}/physics/${module}.c)
    list(APPEND model_headers ${FMU_FRAMEWORK_DIR}/physics/${module}.h)
  endforeach()
  set(includes ${FMU_FRAMEWORK_DIR}/common ${folder} ${FMU_FRAMEWORK_DIR}/physics ${FMI_HEADERS_DIR})

  add_executable(${id}_gen_description ${FMU_FRAMEWORK_DIR}/common/gen_description.c
                                       ${FMU_FRAMEWORK_DIR}/common/variables.c)
  target_include_directories(${id}_gen_description PRIVATE ${includes})
  target_compile_options(${id}_gen_description PRIVATE ${FMU_COMPILE_OPTIONS} ${FMU_EXTRA_FLAG_LIST})
  target_link_options(${id}_gen_description PRIVATE ${FMU_EXTRA_FLAG_LIST})

  set(fmu_files "")
  foreach(version 2 3)
    set(stage ${CMAKE_CURRENT_BINARY_DIR}/stage/fmi${version}/${id})
    set(platform ${FMI${version}_PLATFORM})
    set(all_sources ${FMU_LAYER_SOURCES} ${FMU_FRAMEWORK_DIR}/common/fmi${version}_api.c ${model_sources})
    set(target ${id}_fmi${version})

    add_library(${target} SHARED ${all_sources})
    target_include_directories(${target} PRIVATE ${includes})
    target_compile_options(${target} PRIVATE ${FMU_COMPILE_OPTIONS} ${FMU_EXTRA_FLAG_LIST})
    target_link_options(${target} PRIVATE ${FMU_EXTRA_FLAG_LIST})
    target_link_libraries(${target} PRIVATE m)
    set_target_properties(${target} PROPERTIES OUTPUT_NAME ${id} PREFIX ""
                          LIBRARY_OUTPUT_DIRECTORY ${stage}/binaries/${platform})

    # Shipped flat in sources/, as importers rebuild them (so file names must be unique).
    set(shipped ${all_sources} ${FMU_LAYER_HEADERS} ${model_headers})
    set(source_names "")
    foreach(file ${all_sources})
      get_filename_component(name ${file} NAME)
      list(APPEND source_names ${name})
    endforeach()

    set(fmu ${FMU_OUTPUT_DIR}/fmi${version}/${id}.fmu)
    add_custom_command(
      OUTPUT ${fmu}
      COMMAND ${CMAKE_COMMAND} -E make_directory ${stage}/sources ${FMU_OUTPUT_DIR}/fmi${version}
      COMMAND ${CMAKE_COMMAND} -E copy_if_different ${shipped} ${stage}/sources/
      COMMAND $<TARGET_FILE:${id}_gen_description> ${version} ${stage} ${source_names}
      COMMAND ${CMAKE_COMMAND} -E rm -f ${fmu}
      COMMAND ${CMAKE_COMMAND} -E tar cf ${fmu} --format=zip modelDescription.xml binaries sources
      WORKING_DIRECTORY ${stage}
      DEPENDS ${target} ${id}_gen_description ${shipped}
      COMMENT "Packing ${fmu}"
      VERBATIM)
    list(APPEND fmu_files ${fmu})
  endforeach()
  add_custom_target(${id}_fmus ALL DEPENDS ${fmu_files})
endfunction()
