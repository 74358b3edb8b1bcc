#include "hello_gate.h"

namespace metawall::renderd {

HelloGate::Action HelloGate::connected(uint32_t id, bool all_ready) {
  Action a;
  if (open_) {
    a.hello.push_back(id);
    return a;
  }
  if (id != 0) {
    a.hello.push_back(id);
  } else {
    a.wait = Action::Wait::kStart;
  }
  if (all_ready) open(a);
  return a;
}

HelloGate::Action HelloGate::proven(bool all_ready) {
  Action a;
  if (!open_ && all_ready) open(a);
  return a;
}

void HelloGate::open(Action& a) {
  open_ = true;
  a.wait = Action::Wait::kStop;
  a.hello.push_back(0);
}

bool HelloGate::waitOver() {
  if (open_) return false;
  open_ = true;
  return true;
}

}  // namespace metawall::renderd
