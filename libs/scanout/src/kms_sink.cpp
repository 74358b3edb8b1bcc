#include "metawall/scanout/kms_sink.h"

#include <drm_fourcc.h>
#include <fcntl.h>
#include <poll.h>
#include <sys/mman.h>
#include <unistd.h>
#include <xf86drm.h>
#include <xf86drmMode.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <system_error>
#include <vector>

#include <fmt/format.h>

#include "metawall/core/log.h"

namespace metawall::scanout {
namespace {

std::string errnoText(int err) {
  return std::error_code(err, std::generic_category()).message();
}

std::string nameOf(const drmModeConnector& c) {
  const char* type = drmModeGetConnectorTypeName(c.connector_type);
  return fmt::format("{}-{}", type != nullptr ? type : "Unknown", c.connector_type_id);
}

std::string modeText(const drmModeModeInfo& m) {
  return fmt::format("{}x{}@{}", m.hdisplay, m.vdisplay, m.vrefresh);
}

struct DumbBuffer {
  uint32_t handle = 0, fb = 0, pitch = 0;
  uint64_t size = 0;
  uint8_t* map = nullptr;
};

}  // namespace

struct KmsSink::Device {
  int fd = -1;
  std::string path;
  std::string connector_name;
  uint32_t connector_id = 0, crtc_id = 0;
  drmModeModeInfo mode{};
  DumbBuffer buffers[2];
  int front = 0;  // the buffer on screen
  bool flip_pending = false;
  bool page_flips = true;  // false once the driver refused one: set the CRTC instead
  drmModeCrtc* saved_crtc = nullptr;

  ~Device() {
    waitForFlip();
    if (saved_crtc != nullptr) {
      // Put back what was on screen before us (a console, usually).
      drmModeSetCrtc(fd, saved_crtc->crtc_id, saved_crtc->buffer_id, saved_crtc->x, saved_crtc->y,
                     &connector_id, 1, saved_crtc->mode_valid ? &saved_crtc->mode : nullptr);
      drmModeFreeCrtc(saved_crtc);
    }
    for (DumbBuffer& b : buffers) destroy(b);
    if (fd >= 0) ::close(fd);
  }

  void destroy(DumbBuffer& b) {
    if (b.map != nullptr) munmap(b.map, b.size);
    if (b.fb != 0) drmModeRmFB(fd, b.fb);
    if (b.handle != 0) {
      drm_mode_destroy_dumb destroy_req{};
      destroy_req.handle = b.handle;
      drmIoctl(fd, DRM_IOCTL_MODE_DESTROY_DUMB, &destroy_req);
    }
    b = {};
  }

  core::Status create(DumbBuffer& b) {
    drm_mode_create_dumb create_req{};
    create_req.width = mode.hdisplay;
    create_req.height = mode.vdisplay;
    create_req.bpp = 32;
    if (drmIoctl(fd, DRM_IOCTL_MODE_CREATE_DUMB, &create_req) != 0) {
      return core::Error(fmt::format("{}: cannot create a {} dumb buffer: {}", path, modeText(mode),
                                     errnoText(errno)));
    }
    b.handle = create_req.handle;
    b.pitch = create_req.pitch;
    b.size = create_req.size;
    const uint32_t handles[4] = {b.handle, 0, 0, 0};
    const uint32_t pitches[4] = {b.pitch, 0, 0, 0};
    const uint32_t offsets[4] = {0, 0, 0, 0};
    if (drmModeAddFB2(fd, mode.hdisplay, mode.vdisplay, DRM_FORMAT_XRGB8888, handles, pitches,
                      offsets, &b.fb, 0) != 0) {
      return core::Error(
          fmt::format("{}: cannot add an XRGB8888 framebuffer: {}", path, errnoText(errno)));
    }
    drm_mode_map_dumb map_req{};
    map_req.handle = b.handle;
    if (drmIoctl(fd, DRM_IOCTL_MODE_MAP_DUMB, &map_req) != 0) {
      return core::Error(fmt::format("{}: cannot map a dumb buffer: {}", path, errnoText(errno)));
    }
    void* map = mmap(nullptr, b.size, PROT_READ | PROT_WRITE, MAP_SHARED, fd,
                     static_cast<off_t>(map_req.offset));
    if (map == MAP_FAILED) {
      return core::Error(fmt::format("{}: cannot mmap a dumb buffer: {}", path, errnoText(errno)));
    }
    b.map = static_cast<uint8_t*>(map);
    std::memset(b.map, 0, b.size);  // black borders where the tile is smaller than the mode
    return {};
  }

  static void onFlip(int, unsigned, unsigned, unsigned, void* user) {
    static_cast<Device*>(user)->flip_pending = false;
  }

  // Waits (up to a second) until the last page flip has happened, so that the buffer it left
  // is no longer scanned out.
  void waitForFlip() {
    drmEventContext events{};
    events.version = 2;
    events.page_flip_handler = onFlip;
    for (int tries = 0; flip_pending && tries < 10; ++tries) {
      pollfd p{fd, POLLIN, 0};
      if (::poll(&p, 1, 100) > 0) drmHandleEvent(fd, &events);
    }
    if (flip_pending) {
      MW_WARN("{}: page flip did not complete within 1 s", path);
      flip_pending = false;
    }
  }

  core::Status setCrtc(const DumbBuffer& b) {
    if (drmModeSetCrtc(fd, crtc_id, b.fb, 0, 0, &connector_id, 1, &mode) != 0) {
      const int err = errno;
      return core::Error(fmt::format("{}: cannot set mode {} on {}: {}{}", path, modeText(mode),
                                     connector_name, errnoText(err),
                                     err == EACCES || err == EPERM
                                         ? " (another program, e.g. X or Wayland, is DRM master)"
                                         : ""));
    }
    return {};
  }
};

KmsSink::KmsSink(KmsOptions options, std::unique_ptr<Device> device)
    : options_(std::move(options)), dev_(std::move(device)) {}

KmsSink::~KmsSink() = default;

core::Result<std::unique_ptr<KmsSink>> KmsSink::open(const KmsOptions& options) {
  auto dev = std::make_unique<Device>();
  dev->path = options.device.string();
  dev->fd = ::open(dev->path.c_str(), O_RDWR | O_CLOEXEC);
  if (dev->fd < 0) {
    return core::Error(fmt::format("no KMS device: {}: {}", dev->path, errnoText(errno)));
  }
  uint64_t has_dumb = 0;
  if (drmGetCap(dev->fd, DRM_CAP_DUMB_BUFFER, &has_dumb) != 0) {
    return core::Error(fmt::format("{}: not a DRM device: {}", dev->path, errnoText(errno)));
  }
  if (has_dumb == 0) {
    return core::Error(fmt::format("{}: the driver has no dumb buffers", dev->path));
  }
  drmModeRes* res = drmModeGetResources(dev->fd);
  if (res == nullptr) {
    return core::Error(
        fmt::format("{}: not a KMS device (drmModeGetResources: {})", dev->path, errnoText(errno)));
  }
  // Connector and mode.
  std::string seen;
  drmModeConnector* chosen = nullptr;
  for (int i = 0; i < res->count_connectors && chosen == nullptr; ++i) {
    drmModeConnector* c = drmModeGetConnector(dev->fd, res->connectors[i]);
    if (c == nullptr) continue;
    const std::string cname = nameOf(*c);
    const bool connected = c->connection == DRM_MODE_CONNECTED && c->count_modes > 0;
    seen += fmt::format("{}{}{}", seen.empty() ? "" : ", ", cname, connected ? " (connected)" : "");
    if (options.spec.connector.empty() ? connected : cname == options.spec.connector) {
      chosen = c;
      dev->connector_name = cname;
    } else {
      drmModeFreeConnector(c);
    }
  }
  if (chosen == nullptr) {
    drmModeFreeResources(res);
    if (options.spec.connector.empty()) {
      return core::Error(fmt::format("{}: no connected connector (have: {})", dev->path,
                                     seen.empty() ? "none" : seen));
    }
    return core::Error(fmt::format("{}: no connector named '{}' (have: {})", dev->path,
                                   options.spec.connector, seen.empty() ? "none" : seen));
  }
  const drmModeModeInfo* mode = nullptr;
  std::string modes;
  for (int i = 0; i < chosen->count_modes; ++i) {
    const drmModeModeInfo& m = chosen->modes[i];
    modes += fmt::format("{}{}", modes.empty() ? "" : ", ", modeText(m));
    if (options.spec.mode) {
      const ModeSpec& want = *options.spec.mode;
      if (mode == nullptr && m.hdisplay == want.width && m.vdisplay == want.height &&
          (want.refresh_hz == 0 || static_cast<int>(m.vrefresh) == want.refresh_hz)) {
        mode = &m;
      }
    } else if (mode == nullptr && (m.type & DRM_MODE_TYPE_PREFERRED) != 0) {
      mode = &m;
    }
  }
  if (mode == nullptr && !options.spec.mode && chosen->count_modes > 0) mode = &chosen->modes[0];
  if (mode == nullptr) {
    const std::string want =
        options.spec.mode
            ? fmt::format("{}x{}{}", options.spec.mode->width, options.spec.mode->height,
                          options.spec.mode->refresh_hz != 0
                              ? fmt::format("@{}", options.spec.mode->refresh_hz)
                              : "")
            : "";
    drmModeFreeConnector(chosen);
    drmModeFreeResources(res);
    return core::Error(fmt::format("{}: {} has no mode {} (have: {})", dev->path,
                                   dev->connector_name, want, modes.empty() ? "none" : modes));
  }
  dev->mode = *mode;
  dev->connector_id = chosen->connector_id;
  // A CRTC: the one the connector's encoder drives now, else any its encoders can use.
  if (chosen->encoder_id != 0) {
    if (drmModeEncoder* e = drmModeGetEncoder(dev->fd, chosen->encoder_id)) {
      dev->crtc_id = e->crtc_id;
      drmModeFreeEncoder(e);
    }
  }
  for (int i = 0; i < chosen->count_encoders && dev->crtc_id == 0; ++i) {
    drmModeEncoder* e = drmModeGetEncoder(dev->fd, chosen->encoders[i]);
    if (e == nullptr) continue;
    for (int k = 0; k < res->count_crtcs && k < 32; ++k) {
      if ((e->possible_crtcs & (1u << k)) != 0) {
        dev->crtc_id = res->crtcs[k];
        break;
      }
    }
    drmModeFreeEncoder(e);
  }
  drmModeFreeConnector(chosen);
  drmModeFreeResources(res);
  if (dev->crtc_id == 0) {
    return core::Error(fmt::format("{}: no CRTC can drive {}", dev->path, dev->connector_name));
  }
  for (DumbBuffer& b : dev->buffers) {
    if (core::Status made = dev->create(b); !made) return made.error();
  }
  dev->saved_crtc = drmModeGetCrtc(dev->fd, dev->crtc_id);
  if (core::Status set = dev->setCrtc(dev->buffers[0]); !set) return set.error();
  MW_INFO("kms: {} {} on {}", dev->connector_name, modeText(dev->mode), dev->path);
  return std::unique_ptr<KmsSink>(new KmsSink(options, std::move(dev)));
}

core::Status KmsSink::present(uint64_t frame, std::span<const TileView> tiles) {
  if (finished_) return core::Error(name() + ": present() after finish()");
  Device& d = *dev_;
  for (const TileView& view : tiles) {
    if (view.column != options_.tile.column || view.row != options_.tile.row) continue;
    if (view.tile == nullptr) return core::Error(name() + ": null tile");
    d.waitForFlip();
    DumbBuffer& back = d.buffers[1 - d.front];
    const int w = std::min<int>(view.tile->width(), d.mode.hdisplay);
    const int h = std::min<int>(view.tile->height(), d.mode.vdisplay);
    for (int y = 0; y < h; ++y) {
      const uint32_t* src = view.tile->rgbaRow(y);
      auto* dst = reinterpret_cast<uint32_t*>(back.map + static_cast<size_t>(y) * back.pitch);
      for (int x = 0; x < w; ++x) {
        const uint32_t v = src[x];  // memory R, G, B, A → XRGB8888 (0x00RRGGBB)
        dst[x] = (v & 0xFFu) << 16 | (v & 0xFF00u) | (v >> 16 & 0xFFu);
      }
    }
    if (d.page_flips) {
      if (drmModePageFlip(d.fd, d.crtc_id, back.fb, DRM_MODE_PAGE_FLIP_EVENT, &d) == 0) {
        d.flip_pending = true;
        d.front = 1 - d.front;
        return {};
      }
      MW_WARN("{}: page flip refused ({}); setting the CRTC each frame instead", name(),
              errnoText(errno));
      d.page_flips = false;
    }
    if (core::Status set = d.setCrtc(back); !set) {
      return set.error().context(fmt::format("frame {}", frame));
    }
    d.front = 1 - d.front;
    return {};
  }
  return {};
}

core::Status KmsSink::finish() {
  if (finished_) return {};
  finished_ = true;
  dev_.reset();  // waits for the last flip, restores the CRTC, frees the buffers
  return {};
}

std::string KmsSink::name() const {
  return fmt::format("kms:{}:{}", options_.device.string(),
                     dev_ != nullptr ? dev_->connector_name : options_.spec.connector);
}

const std::string& KmsSink::connectorName() const {
  static const std::string kNone;
  return dev_ != nullptr ? dev_->connector_name : kNone;
}

ModeSpec KmsSink::mode() const {
  if (dev_ == nullptr) return {};
  return {dev_->mode.hdisplay, dev_->mode.vdisplay, static_cast<int>(dev_->mode.vrefresh)};
}

}  // namespace metawall::scanout
