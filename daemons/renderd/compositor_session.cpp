#include "compositor_session.h"

#include <fmt/format.h>

namespace metawall::renderd {
namespace {

CompositorSession::Outcome outcome(CompositorSession::Outcome::Action action, std::string label,
                                   std::string detail) {
  CompositorSession::Outcome o;
  o.action = action;
  o.label = std::move(label);
  o.detail = std::move(detail);
  return o;
}

}  // namespace

CompositorSession::CompositorSession(const auth::StreamKey& key, uint32_t renderer_id,
                                     uint32_t compositor_id, uint64_t wall_fingerprint)
    : handshake_(key, auth::Party{v1::Hello::RENDERER, renderer_id}, wall_fingerprint,
                 auth::Party{v1::Hello::COMPOSITOR, compositor_id}),
      compositor_id_(compositor_id),
      name_(auth::partyName(auth::Party{v1::Hello::COMPOSITOR, compositor_id})) {}

void CompositorSession::reset() {
  said_hello_ = false;
  up_ = false;
}

v1::StreamMessage CompositorSession::hello(uint64_t last_frame) {
  said_hello_ = true;
  up_ = false;
  return handshake_.hello(last_frame);
}

CompositorSession::Outcome CompositorSession::onMessage(const v1::StreamMessage& message) {
  using Action = Outcome::Action;
  switch (message.message_case()) {
    case v1::StreamMessage::kChallenge: {
      if (up_) return outcome(Action::kClose, "compositor_protocol", "a second Challenge");
      if (!said_hello_) {
        // The handshake object would take it as the answer to an older stream's Hello.
        Outcome o = outcome(Action::kRefuse, "protocol", "a Challenge before our Hello");
        o.reply = auth::refusedMessage(o.detail);
        return o;
      }
      Outcome o;
      if (auto refusal = handshake_.onChallenge(message.challenge(), *o.reply.mutable_proof())) {
        o = outcome(Action::kRefuse, std::move(refusal->label), std::move(refusal->message));
        o.reply = auth::refusedMessage(o.detail);
        return o;
      }
      up_ = true;
      o.action = Action::kSendProof;
      return o;
    }
    case v1::StreamMessage::kRefused: {
      return outcome(Action::kRefused, "refused",
                     std::string(auth::loggableReason(message.refused())));
    }
    case v1::StreamMessage::kGrant: {
      if (!up_) {
        return outcome(Action::kClose, "grant_before_proof",
                       "a Grant before the handshake was done");
      }
      if (compositor_id_ != 0) {
        return outcome(Action::kDrop, "grant_not_master",
                       "a Grant, but only the master (compositor 0) grants frames");
      }
      Outcome o;
      o.action = Action::kGrant;
      o.grant = &message.grant();
      return o;
    }
    default:
      break;
  }
  if (!up_) {
    return outcome(Action::kClose, "compositor_protocol",
                   fmt::format("a {} before the handshake was done", auth::messageKind(message)));
  }
  return outcome(
      Action::kDrop, "compositor_protocol",
      fmt::format("a {}, which compositors do not send renderers", auth::messageKind(message)));
}

}  // namespace metawall::renderd
