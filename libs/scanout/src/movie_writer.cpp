#include "metawall/scanout/movie_writer.h"

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/opt.h>
#include <libswscale/swscale.h>
}

#include <unistd.h>

#include <algorithm>
#include <cstdarg>
#include <cstring>
#include <mutex>
#include <system_error>
#include <vector>

#include <fmt/format.h>

#include "metawall/core/log.h"

namespace metawall::scanout {
namespace {

std::string avErrorText(int err) {
  char text[AV_ERROR_MAX_STRING_SIZE] = {};
  av_strerror(err, text, sizeof text);
  return text;
}

// FFmpeg logs to stderr by default, at info level (libx264's statistics at every close): route
// its warnings and errors through our logging and drop the rest.
void onAvLog(void* object, int level, const char* format, va_list args) {
  if (level > AV_LOG_WARNING) return;
  char line[1024];
  int print_prefix = 1;
  av_log_format_line2(object, level, format, args, line, sizeof line, &print_prefix);
  std::string_view text(line);
  while (!text.empty() && (text.back() == '\n' || text.back() == '\r')) text.remove_suffix(1);
  if (text.empty()) return;
  if (level <= AV_LOG_ERROR) {
    MW_ERROR("ffmpeg: {}", text);
  } else {
    MW_WARN("ffmpeg: {}", text);
  }
}

void installAvLog() {
  static std::once_flag once;
  std::call_once(once, [] { av_log_set_callback(onAvLog); });
}

bool supportsYuv420p(const AVCodec* codec) {
  if (codec->pix_fmts == nullptr) return true;  // unknown: let avcodec_open2 decide
  for (const AVPixelFormat* f = codec->pix_fmts; *f != AV_PIX_FMT_NONE; ++f) {
    if (*f == AV_PIX_FMT_YUV420P) return true;
  }
  return false;
}

}  // namespace

struct MovieWriter::State {
  std::filesystem::path path, tmp;
  int width = 0, height = 0, encoded_width = 0, encoded_height = 0, fps = 0;
  AVFormatContext* format = nullptr;
  AVCodecContext* codec = nullptr;
  AVStream* stream = nullptr;
  SwsContext* sws = nullptr;
  AVFrame* frame = nullptr;
  AVPacket* packet = nullptr;
  std::vector<uint8_t> padded;  // encoded size, RGBA, when the source size is odd
  int64_t pushed = 0, last_index = -1;
  bool io_open = false, finished = false, failed = false;

  ~State() {
    av_packet_free(&packet);
    av_frame_free(&frame);
    sws_freeContext(sws);
    avcodec_free_context(&codec);
    if (format != nullptr) {
      if (io_open) avio_closep(&format->pb);
      avformat_free_context(format);
    }
    if (!finished && !tmp.empty()) {
      std::error_code ec;
      std::filesystem::remove(tmp, ec);
    }
  }

  std::string tmpName() const { return tmp.string(); }

  // Opens `encoder` for this movie's size and rate; nullptr (and the reason in `why`) if it
  // refuses.
  AVCodecContext* tryOpen(const AVCodec* encoder, std::string* why) const {
    if (!supportsYuv420p(encoder)) {
      *why = "no yuv420p";
      return nullptr;
    }
    AVCodecContext* ctx = avcodec_alloc_context3(encoder);
    if (ctx == nullptr) {
      *why = "out of memory";
      return nullptr;
    }
    ctx->width = encoded_width;
    ctx->height = encoded_height;
    ctx->pix_fmt = AV_PIX_FMT_YUV420P;
    ctx->time_base = AVRational{1, fps};
    ctx->framerate = AVRational{fps, 1};
    ctx->gop_size = 2 * fps;
    // swscale's RGB → YUV uses BT.601 coefficients and limited range by default; say so.
    ctx->colorspace = AVCOL_SPC_SMPTE170M;
    ctx->color_range = AVCOL_RANGE_MPEG;
    if (format->oformat->flags & AVFMT_GLOBALHEADER) ctx->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
    if (std::strcmp(encoder->name, "libx264") == 0) {
      // veryfast keeps a compositor's frame budget; CRF 18 is visually lossless for renders.
      av_opt_set(ctx->priv_data, "preset", "veryfast", 0);
      av_opt_set(ctx->priv_data, "crf", "18", 0);
    } else if (encoder->id == AV_CODEC_ID_MPEG4) {
      ctx->flags |= AV_CODEC_FLAG_QSCALE;  // constant quality instead of the 200 kb/s default
      ctx->global_quality = FF_QP2LAMBDA * 3;
    }
    const int err = avcodec_open2(ctx, encoder, nullptr);
    if (err < 0) {
      *why = avErrorText(err);
      avcodec_free_context(&ctx);
      return nullptr;
    }
    return ctx;
  }

  core::Status openEncoder() {
    std::string tried;
    std::string why;
    if (const AVCodec* x264 = avcodec_find_encoder_by_name("libx264")) {
      if ((codec = tryOpen(x264, &why)) != nullptr) return {};
      tried += fmt::format(" libx264 ({})", why);
    }
    void* it = nullptr;
    while (const AVCodec* c = av_codec_iterate(&it)) {
      if (!av_codec_is_encoder(c) || c->id != AV_CODEC_ID_H264 ||
          std::strcmp(c->name, "libx264") == 0) {
        continue;
      }
      if ((codec = tryOpen(c, &why)) != nullptr) return {};
      tried += fmt::format(" {} ({})", c->name, why);
    }
    if (const AVCodec* mpeg4 = avcodec_find_encoder_by_name("mpeg4")) {
      if ((codec = tryOpen(mpeg4, &why)) != nullptr) {
        MW_WARN("{}: no H.264 encoder opens (tried:{}); writing MPEG-4 part 2 instead",
                path.string(), tried.empty() ? " none found" : tried);
        return {};
      }
      tried += fmt::format(" mpeg4 ({})", why);
    }
    return core::Error(fmt::format("{}: no usable video encoder (tried:{})", path.string(),
                                   tried.empty() ? " none found" : tried));
  }

  core::Status open() {
    installAvLog();
    std::error_code ec;
    if (path.has_parent_path()) {
      std::filesystem::create_directories(path.parent_path(), ec);
      if (ec) {
        return core::Error(fmt::format("{}: cannot create directory: {}",
                                       path.parent_path().string(), ec.message()));
      }
    }
    tmp = path;
    tmp += fmt::format(".tmp-{}", ::getpid());
    // "mp4" by name: the temporary file's suffix says nothing about its format.
    int err = avformat_alloc_output_context2(&format, nullptr, "mp4", tmpName().c_str());
    if (err < 0 || format == nullptr) {
      return core::Error(fmt::format("{}: no MP4 muxer: {}", path.string(), avErrorText(err)));
    }
    if (core::Status opened = openEncoder(); !opened) return opened;
    stream = avformat_new_stream(format, nullptr);
    if (stream == nullptr) return core::Error(path.string() + ": cannot add a video stream");
    stream->time_base = codec->time_base;
    stream->avg_frame_rate = codec->framerate;
    err = avcodec_parameters_from_context(stream->codecpar, codec);
    if (err < 0) return core::Error(fmt::format("{}: {}", path.string(), avErrorText(err)));
    err = avio_open(&format->pb, tmpName().c_str(), AVIO_FLAG_WRITE);
    if (err < 0)
      return core::Error(fmt::format("{}: cannot create: {}", tmpName(), avErrorText(err)));
    io_open = true;
    err = avformat_write_header(format, nullptr);
    if (err < 0) {
      return core::Error(
          fmt::format("{}: cannot write the MP4 header: {}", tmpName(), avErrorText(err)));
    }
    frame = av_frame_alloc();
    packet = av_packet_alloc();
    if (frame == nullptr || packet == nullptr)
      return core::Error(path.string() + ": out of memory");
    frame->format = AV_PIX_FMT_YUV420P;
    frame->width = encoded_width;
    frame->height = encoded_height;
    err = av_frame_get_buffer(frame, 0);
    if (err < 0) return core::Error(fmt::format("{}: {}", path.string(), avErrorText(err)));
    sws =
        sws_getContext(encoded_width, encoded_height, AV_PIX_FMT_RGBA, encoded_width,
                       encoded_height, AV_PIX_FMT_YUV420P, SWS_BILINEAR, nullptr, nullptr, nullptr);
    if (sws == nullptr) return core::Error(path.string() + ": no RGBA to yuv420p conversion");
    if (encoded_width != width || encoded_height != height) {
      padded.resize(static_cast<size_t>(encoded_width) * static_cast<size_t>(encoded_height) * 4);
    }
    return {};
  }

  // Sends `f` (nullptr: flush) and writes every packet the encoder has ready.
  core::Status encode(const AVFrame* f) {
    int err = avcodec_send_frame(codec, f);
    if (err < 0)
      return core::Error(fmt::format("{}: encoder: {}", path.string(), avErrorText(err)));
    for (;;) {
      err = avcodec_receive_packet(codec, packet);
      if (err == AVERROR(EAGAIN) || err == AVERROR_EOF) return {};
      if (err < 0)
        return core::Error(fmt::format("{}: encoder: {}", path.string(), avErrorText(err)));
      av_packet_rescale_ts(packet, codec->time_base, stream->time_base);
      packet->stream_index = stream->index;
      err = av_interleaved_write_frame(format, packet);  // takes the packet's reference
      if (err < 0)
        return core::Error(fmt::format("{}: cannot write: {}", tmpName(), avErrorText(err)));
    }
  }
};

MovieWriter::MovieWriter(std::unique_ptr<State> state) : s_(std::move(state)) {}
MovieWriter::~MovieWriter() = default;

core::Result<std::unique_ptr<MovieWriter>> MovieWriter::open(const std::filesystem::path& path,
                                                             int width, int height, int fps) {
  if (width < 1 || height < 1 || width > 16384 || height > 16384) {
    return core::Error(fmt::format("{}: movie size must be 1–16384 pixels a side, got {}x{}",
                                   path.string(), width, height));
  }
  if (fps < 1 || fps > 1000) {
    return core::Error(fmt::format("{}: fps must be in [1, 1000], got {}", path.string(), fps));
  }
  auto state = std::make_unique<State>();
  state->path = path;
  state->width = width;
  state->height = height;
  state->encoded_width = width + (width & 1);
  state->encoded_height = height + (height & 1);
  state->fps = fps;
  if (core::Status opened = state->open(); !opened) return opened.error();
  return std::unique_ptr<MovieWriter>(new MovieWriter(std::move(state)));
}

core::Status MovieWriter::pushFrame(std::span<const uint8_t> rgba, size_t stride, int64_t index) {
  State& s = *s_;
  if (s.finished) return core::Error(s.path.string() + ": frame pushed after finish()");
  if (s.failed) return core::Error(s.path.string() + ": an earlier write failed");
  const size_t row_bytes = static_cast<size_t>(s.width) * 4;
  if (stride < row_bytes || rgba.size() < stride * static_cast<size_t>(s.height - 1) + row_bytes) {
    return core::Error(fmt::format("{}: frame of {} bytes (stride {}) is too small for {}x{}",
                                   s.path.string(), rgba.size(), stride, s.width, s.height));
  }
  if (index <= s.last_index) {
    return core::Error(fmt::format("{}: frame index {} after {}: indices must increase",
                                   s.path.string(), index, s.last_index));
  }
  const uint8_t* src = rgba.data();
  size_t src_stride = stride;
  if (!s.padded.empty()) {
    // yuv420p needs even sizes: repeat the last column and row, so chroma does not bleed black.
    const size_t out_stride = static_cast<size_t>(s.encoded_width) * 4;
    for (int y = 0; y < s.encoded_height; ++y) {
      const uint8_t* in = rgba.data() + static_cast<size_t>(std::min(y, s.height - 1)) * stride;
      uint8_t* out = s.padded.data() + static_cast<size_t>(y) * out_stride;
      std::memcpy(out, in, row_bytes);
      if (s.encoded_width != s.width) std::memcpy(out + row_bytes, in + row_bytes - 4, 4);
    }
    src = s.padded.data();
    src_stride = out_stride;
  }
  int err = av_frame_make_writable(s.frame);
  if (err < 0) return core::Error(fmt::format("{}: {}", s.path.string(), avErrorText(err)));
  const int src_linesize = static_cast<int>(src_stride);
  sws_scale(s.sws, &src, &src_linesize, 0, s.encoded_height, s.frame->data, s.frame->linesize);
  s.frame->pts = index;
  core::Status sent = s.encode(s.frame);
  if (!sent) {
    s.failed = true;
    return sent;
  }
  s.last_index = index;
  ++s.pushed;
  return {};
}

core::Status MovieWriter::finish() {
  State& s = *s_;
  if (s.finished) return core::Error(s.path.string() + ": finish() called twice");
  if (s.failed) return core::Error(s.path.string() + ": not written: an earlier write failed");
  if (core::Status flushed = s.encode(nullptr); !flushed) return flushed;
  int err = av_write_trailer(s.format);
  if (err < 0) {
    return core::Error(
        fmt::format("{}: cannot write the MP4 trailer: {}", s.tmpName(), avErrorText(err)));
  }
  err = avio_closep(&s.format->pb);
  s.io_open = false;
  if (err < 0)
    return core::Error(fmt::format("{}: cannot close: {}", s.tmpName(), avErrorText(err)));
  std::error_code ec;
  std::filesystem::rename(s.tmp, s.path, ec);
  if (ec) {
    return core::Error(fmt::format("{}: cannot rename {} onto it: {}", s.path.string(), s.tmpName(),
                                   ec.message()));
  }
  s.finished = true;
  return {};
}

int MovieWriter::width() const {
  return s_->width;
}
int MovieWriter::height() const {
  return s_->height;
}
int MovieWriter::encodedWidth() const {
  return s_->encoded_width;
}
int MovieWriter::encodedHeight() const {
  return s_->encoded_height;
}
std::string MovieWriter::codecName() const {
  return s_->codec->codec->name;
}
int64_t MovieWriter::framesPushed() const {
  return s_->pushed;
}
const std::filesystem::path& MovieWriter::path() const {
  return s_->path;
}

}  // namespace metawall::scanout
