// nanobind's own library, compiled into the fast-step extension (what nanobind's CMake support builds as a static
// library): its combined source, with NB_BUILD defined for this translation unit only.
#define NB_BUILD
#include <nb_combined.cpp>
