// metawall_packaged_units PREFIX OUT: writes the packaged defaults for an installation under
// PREFIX (launch::packagedUnits: units, udev rule, sysusers.d entry) into OUT, paths as under the
// prefix (OUT/lib/systemd/system/...). The top CMakeLists runs it from install(CODE) with the
// prefix of that install (/usr under CPack), so that the packaged units come from the same
// templates and substitutions as those `metawall-launch units` writes for a node. Built, never
// installed.
#include <string>

#include <fmt/format.h>

#include "metawall/core/exit_codes.h"
#include "metawall/launch/systemd_units.h"

int main(int argc, char** argv) {
  if (argc != 3 || argv[1][0] != '/') {
    fmt::print(stderr, "usage: metawall_packaged_units ABSOLUTE_PREFIX OUT_DIR\n");
    return metawall::core::kExitUsage;
  }
  const auto files = metawall::launch::packagedUnits(argv[1]);
  if (auto s = metawall::launch::writeFiles(files, argv[2]); !s) {
    fmt::print(stderr, "metawall_packaged_units: {}\n", s.error().message());
    return metawall::core::kExitFailure;
  }
  for (const auto& f : files) fmt::print("{}\n", f.path.string());
  return 0;
}
