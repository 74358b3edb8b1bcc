#include "metawall/daemon/hello.h"

#include <gtest/gtest.h>

namespace metawall::daemon {
namespace {

TEST(Hello, CarriesThisBuildsVersionAndTheGivenFields) {
  const v1::StreamMessage m = helloMessage(v1::Hello::RENDERER, 7, 0xabcdef, 42);
  ASSERT_TRUE(m.has_hello());
  EXPECT_EQ(m.hello().role(), v1::Hello::RENDERER);
  EXPECT_EQ(m.hello().id(), 7u);
  EXPECT_EQ(m.hello().wall_fingerprint(), 0xabcdefu);
  EXPECT_EQ(m.hello().version(), kStreamProtocolVersion);
  EXPECT_EQ(m.hello().last_frame(), 42u);
  EXPECT_TRUE(checkHello(m.hello(), 0xabcdef, 42));
}

TEST(Hello, RefusesAnotherVersionAnotherWallOrAFrameBeyondTheLargest) {
  v1::Hello hello = helloMessage(v1::Hello::COMPOSITOR, 1, 5, 10).hello();
  hello.set_version(kStreamProtocolVersion + 1);
  auto s = checkHello(hello, 5, 100);
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message().find("protocol version"), std::string::npos);

  hello.set_version(kStreamProtocolVersion);
  s = checkHello(hello, 6, 100);
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message().find("wall fingerprint"), std::string::npos);

  s = checkHello(hello, 5, 9);
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message().find("last frame 10"), std::string::npos);
}

}  // namespace
}  // namespace metawall::daemon
