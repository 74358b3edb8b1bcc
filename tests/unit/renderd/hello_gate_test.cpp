// The Hello gate (daemons/renderd hello_gate.h): at start-up the master hears our Hello only once
// every compositor is reached, or once kHelloWait has passed; after that every Hello goes at once.
#include "hello_gate.h"

#include <gtest/gtest.h>

#include <vector>

namespace metawall::renderd {
namespace {

using Wait = HelloGate::Action::Wait;
using Ids = std::vector<uint32_t>;

TEST(HelloGateTest, MasterHearsHelloOnlyOnceEveryCompositorIsUp) {
  HelloGate gate;
  auto a = gate.connected(1, /*all_connected=*/false);
  EXPECT_EQ(a.hello, Ids{1});  // the others hear from us at once
  EXPECT_EQ(a.wait, Wait::kKeep);
  a = gate.connected(0, false);
  EXPECT_EQ(a.hello, Ids{});        // held back...
  EXPECT_EQ(a.wait, Wait::kStart);  // ...for at most kHelloWait
  EXPECT_FALSE(gate.open());
  a = gate.connected(2, true);
  EXPECT_EQ(a.hello, (Ids{2, 0}));
  EXPECT_EQ(a.wait, Wait::kStop);
  EXPECT_TRUE(gate.open());
  EXPECT_FALSE(gate.waitOver());  // a timer that fires anyway changes nothing
}

TEST(HelloGateTest, MasterThatConnectsLastHearsHelloAtOnce) {
  HelloGate gate;
  EXPECT_EQ(gate.connected(1, false).hello, Ids{1});
  const auto a = gate.connected(0, true);
  EXPECT_EQ(a.hello, Ids{0});
  EXPECT_EQ(a.wait, Wait::kStop);
  EXPECT_TRUE(gate.open());
}

TEST(HelloGateTest, WallOfOneCompositorSaysHelloToItsMasterAtOnce) {
  HelloGate gate;
  const auto a = gate.connected(0, true);
  EXPECT_EQ(a.hello, Ids{0});
  EXPECT_EQ(a.wait, Wait::kStop);
}

TEST(HelloGateTest, MasterReconnectingBeforeTheGateOpensRestartsTheWait) {
  HelloGate gate;
  EXPECT_EQ(gate.connected(0, false).wait, Wait::kStart);
  const auto a = gate.connected(0, false);
  EXPECT_EQ(a.hello, Ids{});
  EXPECT_EQ(a.wait, Wait::kStart);
  EXPECT_FALSE(gate.open());
}

TEST(HelloGateTest, WaitRunningOutOpensTheGateOnce) {
  HelloGate gate;
  gate.connected(0, false);
  EXPECT_TRUE(gate.waitOver());  // the caller says Hello to the master now
  EXPECT_TRUE(gate.open());
  EXPECT_FALSE(gate.waitOver());
}

TEST(HelloGateTest, MasterHearsHelloOnceTheLastOtherCompositorProvedItself) {
  HelloGate gate;
  EXPECT_EQ(gate.connected(1, false).hello, Ids{1});
  EXPECT_EQ(gate.connected(0, false).wait, Wait::kStart);  // compositor 1 has not proved itself
  auto a = gate.proven(false);                             // a compositor, not the last one
  EXPECT_EQ(a.hello, Ids{});
  EXPECT_FALSE(gate.open());
  a = gate.proven(true);
  EXPECT_EQ(a.hello, Ids{0});
  EXPECT_EQ(a.wait, Wait::kStop);
  EXPECT_TRUE(gate.open());
  // Once open, a proof changes nothing: the Hellos go at connect.
  a = gate.proven(true);
  EXPECT_EQ(a.hello, Ids{});
  EXPECT_EQ(a.wait, Wait::kKeep);
}

TEST(HelloGateTest, OnceOpenEveryReconnectionSaysHelloAtOnce) {
  HelloGate gate;
  gate.connected(0, false);
  ASSERT_TRUE(gate.waitOver());
  // A compositor that comes up late, and a master or compositor that restarted.
  for (uint32_t id : {2u, 0u, 1u}) {
    const auto a = gate.connected(id, false);
    EXPECT_EQ(a.hello, Ids{id});
    EXPECT_EQ(a.wait, Wait::kKeep);
  }
}

}  // namespace
}  // namespace metawall::renderd
