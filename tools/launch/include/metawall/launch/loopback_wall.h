// The wall file a launcher run gives every daemon (the README's "stats.json"): a copy of the
// user's wall file with every address on 127.0.0.1 and every port one the kernel said was free,
// so that several runs (or a run beside a test) never collide, and every daemon still reads one
// file with one fingerprint (stream Hello.wall_fingerprint).
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "metawall/core/result.h"
#include "metawall/v1/wall.pb.h"

namespace metawall::launch {

// One port per socket of the stack.
struct LoopbackPorts {
  uint16_t stated_udp = 0;
  uint16_t stated_query = 0;
  uint16_t stated_http = 0;
  std::vector<uint16_t> compositor_listen;   // by compositor id
  std::vector<uint16_t> compositor_metrics;  // by compositor id
  std::vector<uint16_t> renderer_metrics;    // by renderer id
};

// Asks the kernel for every port `wall` needs: binds 127.0.0.1:0 (UDP for stated's ingest, TCP
// for the rest), reads the port and closes the socket, holding every socket open until all are
// picked so that no two ports are equal. A port may of course be taken by someone else before
// its daemon binds it; the daemon then fails to start with "Address already in use" and the
// launcher says so. Errors name the socket call that failed.
core::Result<LoopbackPorts> pickLoopbackPorts(const v1::WallFile& wall);

// Pure: `wall` with stated's udp/query/http at 127.0.0.1 and `ports`, every renderer's host
// 127.0.0.1 and metrics port, every compositor's listen address and metrics port; a relative
// keys_file made absolute against `wall_dir` (the copy lives elsewhere). Compositors and
// renderers are matched to the ports by id. Precondition: `ports` has an entry for every id
// (as pickLoopbackPorts gives).
v1::WallFile loopbackWall(const v1::WallFile& wall, const LoopbackPorts& ports,
                          const std::filesystem::path& wall_dir);

// The web handheld's device range when the wall file says nothing (WebHandheld's defaults).
inline constexpr uint32_t kDefaultWebFirstDevice = 100;
inline constexpr uint32_t kDefaultWebMaxPhones = 8;

// Pure: the wall a live run (launcher.h "Live") gives its daemons, from the loopback copy
// `wall`: every tile of every compositor goes to compositor 0, in the wall file's order, and the
// other compositors are left out, so that the master composites and shows the whole wall (the
// wall's fingerprint leaves the compositors out, so the data set still matches). With `web` it
// has a web section listening on `web_listen`, its device range the wall file's or the defaults
// above written out (so that metawall-webd and `metawall-ctl pair` agree on it), its host
// 127.0.0.1 and no public_url (the launcher finds the URL itself); without, none.
v1::WallFile liveWall(const v1::WallFile& wall, bool web, const std::string& web_listen);

// Writes `wall` in protobuf text format to `path` through a temporary file and a rename.
core::Status writeWallFile(const v1::WallFile& wall, const std::filesystem::path& path);

}  // namespace metawall::launch
