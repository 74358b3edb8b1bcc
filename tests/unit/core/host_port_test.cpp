#include "metawall/core/host_port.h"

#include <gtest/gtest.h>

namespace metawall::core {
namespace {

TEST(HostPort, ParsesIpv4AndIpv6) {
  auto a = parseHostPort("127.0.0.1:80");
  ASSERT_TRUE(a);
  EXPECT_EQ(a->host, "127.0.0.1");
  EXPECT_EQ(a->port, 80);
  auto b = parseHostPort("[::1]:0");
  ASSERT_TRUE(b);
  EXPECT_EQ(b->host, "::1");
  auto c = parseHostPort("localhost:65535");
  ASSERT_TRUE(c);
  EXPECT_EQ(c->port, 65535);
}

TEST(HostPort, FormatsWhatItParses) {
  EXPECT_EQ(formatHostPort("127.0.0.1", 7000), "127.0.0.1:7000");
  EXPECT_EQ(formatHostPort("::1", 80), "[::1]:80");
  auto back = parseHostPort(formatHostPort("::1", 80));
  ASSERT_TRUE(back);
  EXPECT_EQ(back->host, "::1");
  EXPECT_EQ(back->port, 80);
}

TEST(HostPort, ErrorsQuoteTheText) {
  EXPECT_EQ(parseHostPort(":80").error().message(), "':80' has no host");
  EXPECT_EQ(parseHostPort("h:").error().message(), "'h:' has no port in 0..65535");
  EXPECT_EQ(parseHostPort("h:8x").error().message(), "'h:8x' has no port in 0..65535");
  EXPECT_EQ(parseHostPort("h:65536").error().message(), "'h:65536' has no port in 0..65535");
  EXPECT_EQ(parseHostPort("h:+80").error().message(), "'h:+80' has no port in 0..65535");
  EXPECT_EQ(parseHostPort("nocolon").error().message(), "'nocolon' is not HOST:PORT");
  EXPECT_EQ(parseHostPort("[::1]80").error().message(), "'[::1]80' is not [IPv6]:PORT");
}

}  // namespace
}  // namespace metawall::core
