// The web handheld's address in a live run (tools/launch web_url.h).
#include "metawall/launch/web_url.h"

#include <gtest/gtest.h>

#include <arpa/inet.h>

namespace metawall::launch {
namespace {

TEST(WebUrlTest, AWildcardHostBecomesThisMachinesAddressAndThePortTheBoundOne) {
  for (const char* listen : {"0.0.0.0:8080", "[::]:8080", "*:8080", ":8080"}) {
    auto url = webBaseUrl(listen, 41234, "192.168.1.20");
    ASSERT_TRUE(url) << listen << ": " << url.error().message();
    EXPECT_EQ(*url, "http://192.168.1.20:41234") << listen;
  }
}

TEST(WebUrlTest, ANamedHostIsKept) {
  EXPECT_EQ(*webBaseUrl("127.0.0.1:0", 40001, "10.0.0.5"), "http://127.0.0.1:40001");
  EXPECT_EQ(*webBaseUrl("wall.lab:80", 80, "10.0.0.5"), "http://wall.lab:80");
  EXPECT_EQ(*webBaseUrl("[fe80::1]:80", 8080, "10.0.0.5"), "http://[fe80::1]:8080");
}

TEST(WebUrlTest, BadInputIsAClearError) {
  auto no_port = webBaseUrl("127.0.0.1:0", 0, "10.0.0.5");
  ASSERT_FALSE(no_port);
  EXPECT_NE(no_port.error().message().find("bound no port"), std::string::npos);
  auto bad = webBaseUrl("nonsense", 80, "10.0.0.5");
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message().find("web listen 'nonsense'"), std::string::npos)
      << bad.error().message();
}

TEST(WebUrlTest, WildcardHosts) {
  for (const char* h : {"", "0.0.0.0", "::", "[::]", "*"}) EXPECT_TRUE(isWildcardHost(h)) << h;
  for (const char* h : {"127.0.0.1", "localhost", "::1"}) EXPECT_FALSE(isWildcardHost(h)) << h;
}

TEST(WebUrlTest, ThisMachinesAddressIsADottedQuadOffLoopbackOrTheLoopbackFallback) {
  const std::string ip = firstNonLoopbackIpv4();
  in_addr a{};
  ASSERT_EQ(inet_pton(AF_INET, ip.c_str(), &a), 1) << ip;
  if (ip != "127.0.0.1") {
    EXPECT_FALSE(ip.starts_with("127.")) << ip;
  }
}

TEST(WebUrlTest, ReadsTheBoundPortFromWebdsPortFile) {
  EXPECT_EQ(*webdPortFromFile("listen=40123\nmetrics=0\n"), 40123);
  EXPECT_EQ(*webdPortFromFile("listen=0.0.0.0:8080\n"), 8080);
  EXPECT_EQ(*webdPortFromFile("http=127.0.0.1:9000\n"), 9000);
  for (const char* bad :
       {"", "metrics=1\n", "listen=0\n", "listen=x\n", "listen=70000\n", "garbage\n"}) {
    EXPECT_FALSE(webdPortFromFile(bad)) << bad;
  }
}

}  // namespace
}  // namespace metawall::launch
