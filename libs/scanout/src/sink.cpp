#include "metawall/scanout/sink.h"

namespace metawall::scanout {

Sink::~Sink() = default;

}  // namespace metawall::scanout
