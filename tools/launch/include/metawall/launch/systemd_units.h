// A node's share of a wall as systemd units (deploy/systemd): which daemons of the wall
// file run on a host, their unit instances and per-instance environment files, a udev rule that
// lets stated open the configured USB pointers and a sysusers.d entry for the group that rule
// names. The unit templates themselves are deploy/systemd/*.service; this fills them in for an
// installation (binary directory, paths) so that `systemd-analyze verify` can check the result.
//
// The wall's stream key (docs/SECURITY.md) is one file for the whole wall, config_dir/stream.key
// on every node: each unit hands it to its daemon as the systemd credential "stream-key"
// (LoadCredential=), which the daemon reads from $CREDENTIALS_DIRECTORY with no flag
// (auth::resolveStreamKeyPath). ensureStreamKey makes it once, beside the wall copy; it is never
// replaced, since every node of the wall must hold the same one.
//
// Which daemons run on `node`: renderers whose `host` is node; compositors whose `listen` host
// is node; stated when the host of stated.udp or of stated.query (tcp:HOST:PORT) is node;
// metawall-webd, for a wall with a web section, on webHost(). Node names are compared as written
// (a wall file that says 10.0.0.5 wants --node 10.0.0.5).
//
// The web handheld's thumbnail: on webd's node, the master compositor (when it runs there) also
// scans out to thumb:kWebThumbnailFile, in a runtime directory of its own that its drop-in makes
// readable by every user (webd runs as another dynamic user), and webd gets --thumbnail of it.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "metawall/core/result.h"
#include "metawall/launch/supervisor.h"
#include "metawall/v1/wall.pb.h"
#include "metawall/wall/frame_view.h"

namespace metawall::launch {

struct UnitOptions {
  std::string node;  // host name as the wall file writes it
  // Where metawall-* are installed: by default beside this program (the installed
  // metawall-launch runs the node's units: /usr/bin for the package, PREFIX/bin for
  // `cmake --install`).
  std::filesystem::path bin_dir = selfDir();
  // Where the wall file, keys and environment files are installed on the node.
  std::filesystem::path config_dir = "/etc/metawall";
  // metawall-prep's output: readable by every (dynamic) user, outside any unit's StateDirectory.
  std::filesystem::path dataset_dir = "/srv/metawall/dataset";
  wall::ViewMode mode = wall::ViewMode::kFoveated;  // renderd/compositord --mode
  // Each compositor's --out; "kms" takes the connector and mode from its wall-file entry.
  std::string compositor_out = "kms";
  std::string usb_group = "metawall-usb";  // the group the udev rule gives the pointers to
  // Where the README of deploy/systemd is installed (as systemd.md, in the documentation
  // directory of the prefix this program runs from): each unit's Documentation=.
  std::filesystem::path doc_dir = selfDir().parent_path() / METAWALL_INSTALL_REL_DOCDIR;
  // The node's GPU, for renderd's DeviceAllow=: "mesa" (a Mesa driver: the DRM nodes,
  // /dev/dri/renderD*), "nvidia" (the DRM nodes and /dev/nvidiactl, /dev/nvidia0..N-1,
  // /dev/nvidia-uvm, /dev/nvidia-modeset) or "none" (llvmpipe: no device at all).
  std::string gpu = "mesa";
  int nvidia_gpus = 1;  // N of /dev/nvidia0..N-1 with gpu "nvidia"
};

// The GPU of this machine as UnitOptions::gpu says it, from the nodes under `dev`: "nvidia" when
// there is a /dev/nvidiactl, else "mesa" (a DRM render node, or none: llvmpipe works either way).
// `nvidia_gpus` gets the number of /dev/nvidiaN.
std::string detectGpu(const std::filesystem::path& dev, int& nvidia_gpus);

// Whether `node` (as the wall file writes it) names this machine: its host name, "localhost",
// or one of its interface addresses.
bool isLocalNode(const std::string& node);

// The web handheld's node: the wall's web.host, else the host of the master compositor's listen
// address; empty for a wall without a web section.
std::string webHost(const v1::WallFile& wall);

// The master compositor's thumbnail on webd's node (RuntimeDirectory= of its drop-in).
inline constexpr const char* kWebThumbnailDir = "/run/metawall-thumbnail";
inline constexpr const char* kWebThumbnailFile = "/run/metawall-thumbnail/thumbnail.png";

// The stream key's name in config_dir (and in the output's metawall/).
inline constexpr const char* kStreamKeyFile = "stream.key";

struct GeneratedFile {
  std::filesystem::path path;  // relative to the output directory
  std::string content;
};

struct NodeUnits {
  bool stated = false;
  bool webd = false;                  // metawall-webd runs here (webHost)
  std::vector<uint32_t> renderers;    // ids on this node, ascending
  std::vector<uint32_t> compositors;  // ids on this node, ascending
  // Instance names to enable, e.g. "metawall-renderd@3.service".
  std::vector<std::string> instances;
  // systemd/ (units and metawall.target), metawall/ (wall file and environment files, for
  // config_dir), udev/ (the wall's marking rule and the group rule), sysusers.d/. Not the stream
  // key: it is made once per wall (ensureStreamKey), not with each node's files.
  std::vector<GeneratedFile> files;
};

// The units of `node`. `wall_text` is the wall file as given, installed as
// config_dir/wall.textproto. renderd's unit may open the devices of options.gpu. Every unit
// (stated, renderd@, compositord@, webd) loads config_dir/stream.key as its credential
// "stream-key", and its header says that the key must be on every node of the wall at that path. An
// Error when the node runs nothing, listing the hosts the wall names, when mode is neither foveated
// nor fullres, or gpu is none of mesa, nvidia, none.
core::Result<NodeUnits> nodeUnits(const v1::WallFile& wall, const std::string& wall_text,
                                  const UnitOptions& options);

// The udev property that marks a USB device as a pointer of the wall, and the two rules: the
// wall's (which devices: its usb_pointers' VID:PID get the mark) and the generic one that the
// package installs in /usr/lib/udev/rules.d (marked devices get the group). Numbered so that the
// marks are set first; udev reads both directories in the order of the files' names.
inline constexpr const char* kUsbPointerProperty = "METAWALL_USB_POINTER";
inline constexpr const char* kUdevMarkRuleFile = "70-metawall-usb-pointers.rules";
inline constexpr const char* kUdevGroupRuleFile = "71-metawall-usb-group.rules";

// The udev rule for the wall's usb_pointers (empty when it has none): each VID:PID's usb device
// node gets the property kUsbPointerProperty=1. It names `group` only in its comment: the group
// comes from usbGroupRule. hidraw/input nodes are left to the kernel's drivers.
std::string udevRule(const v1::WallFile& wall, const std::string& group);

// The rule that gives every usb device marked kUsbPointerProperty=1 to `group`, mode 0660, so that
// stated (SupplementaryGroups=group) may open it through libusb.
std::string usbGroupRule(const std::string& group);

// The packaged defaults for an installation under `prefix` (/usr for the Debian package), paths
// relative to the prefix: lib/systemd/system/ (the daemon units, webd's and the bridge's among
// them, and metawall.target), lib/udev/rules.d/ (usbGroupRule of metawall-usb) and
// lib/sysusers.d/metawall.conf (that group). The same templates and substitutions as nodeUnits,
// for no wall: programs in PREFIX/bin, configuration in /etc/metawall, notes in
// PREFIX/share/doc/metawall, renderd's devices as for --gpu mesa, every daemon unit loading
// /etc/metawall/stream.key, and a metawall.target without Wants= (each enabled instance joins it
// through its WantedBy=metawall.target). A node's own units from nodeUnits, installed in /etc, take
// their place by name.
std::vector<GeneratedFile> packagedUnits(const std::filesystem::path& prefix);

// Writes every file under `dir` (created as needed), each through a temporary name and a rename.
core::Status writeFiles(const std::vector<GeneratedFile>& files, const std::filesystem::path& dir);

// Makes the wall's stream key at `path` (mode 0600, a fresh random one: auth::writeNewStreamKey)
// unless a file is there already, which is kept as it is: true when it made one. An Error when
// the file there is not a usable key (its words say why: mode, length) or when it cannot be
// written; a bad key is never replaced, so that a wall's key is only ever changed on purpose.
core::Result<bool> ensureStreamKey(const std::filesystem::path& path);

}  // namespace metawall::launch
