cmake_minimum_required(VERSION 3.18)
project(jismpc VERSION 0.1.0 LANGUAGES CXX)

option(JISMPC_NATIVE "Tune the core for the building machine's CPU (-march=native)" OFF)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# Eigen: the system's (e.g. Debian libeigen3-dev) when present, else the cmeel-eigen wheel of the
# Python that builds us (a build requirement in pyproject.toml).
find_package(Eigen3 3.3 NO_MODULE QUIET)
if(NOT Eigen3_FOUND)
  find_package(Python COMPONENTS Interpreter REQUIRED)
  execute_process(
    COMMAND "${Python_EXECUTABLE}" -c
            "import importlib.metadata as m; print(m.distribution('cmeel-eigen').locate_file('cmeel.prefix'))"
    OUTPUT_VARIABLE JISMPC_CMEEL_PREFIX
    OUTPUT_STRIP_TRAILING_WHITESPACE
    ERROR_QUIET)
  find_package(Eigen3 3.3 NO_MODULE QUIET PATHS "${JISMPC_CMEEL_PREFIX}" NO_DEFAULT_PATH)
  if(NOT Eigen3_FOUND)
    message(FATAL_ERROR
      "Eigen3 >= 3.3 not found: install libeigen3-dev, or the cmeel-eigen wheel into ${Python_EXECUTABLE} "
      "(or pass -DPython_EXECUTABLE=<a Python that has it>), or set Eigen3_DIR.")
  endif()
endif()
message(STATUS "jismpc: Eigen ${Eigen3_VERSION} from ${Eigen3_DIR}")

file(GLOB JISMPC_CORE_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/csrc/*.cpp")
add_library(jismpc_core SHARED ${JISMPC_CORE_SOURCES})
target_include_directories(jismpc_core PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}/csrc/include")
target_link_libraries(jismpc_core PRIVATE Eigen3::Eigen)
target_compile_definitions(jismpc_core PRIVATE JISMPC_VERSION="${PROJECT_VERSION}")
set_target_properties(jismpc_core PROPERTIES
  CXX_STANDARD 17
  CXX_STANDARD_REQUIRED ON
  CXX_EXTENSIONS OFF
  CXX_VISIBILITY_PRESET hidden
  VISIBILITY_INLINES_HIDDEN ON)
# Release flags of GCC and Clang are -O3 -DNDEBUG.
if(NOT MSVC)
  target_compile_options(jismpc_core PRIVATE -Wall -Wextra)
endif()
if(JISMPC_NATIVE)
  target_compile_options(jismpc_core PRIVATE -march=native)
endif()

# Into the package folder: site-packages/jismpc under scikit-build-core; <prefix>/jismpc otherwise
# (cmake --install <build> --prefix <repo> gives an in-place build).
install(TARGETS jismpc_core LIBRARY DESTINATION jismpc RUNTIME DESTINATION jismpc)
