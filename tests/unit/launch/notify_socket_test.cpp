// The launcher's NOTIFY_SOCKET (tools/launch notify_socket.h): what sd_notify sends on it
// arrives with the sender's pid, and READY=1 is recognised among a notification's lines.
#include "metawall/launch/notify_socket.h"

#include <gtest/gtest.h>
#include <stdlib.h>
#include <unistd.h>

#include <chrono>
#include <string>
#include <vector>

#include "metawall/net/event_loop.h"
#include "metawall/net/systemd.h"

namespace metawall::launch {
namespace {

TEST(NotifySocketTest, NotificationArrivesWithTheSendersPid) {
  net::EventLoop loop;
  std::vector<std::pair<pid_t, std::string>> got;
  auto socket = NotifySocket::open(loop, [&](pid_t pid, const std::string& message) {
    got.emplace_back(pid, message);
    loop.stop();
  });
  ASSERT_TRUE(socket.ok()) << socket.error().message();
  const std::string address = (*socket)->address();
  EXPECT_EQ(address.rfind("@metawall-launch-" + std::to_string(getpid()) + "-", 0), 0u);

  // The daemons' own client (libs/net systemd.h) finds it through NOTIFY_SOCKET as under systemd.
  ASSERT_EQ(setenv("NOTIFY_SOCKET", address.c_str(), 1), 0);
  const bool sent = net::notifyReady();
  unsetenv("NOTIFY_SOCKET");
  ASSERT_TRUE(sent);
  loop.runFor(std::chrono::seconds(3));
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].first, getpid());
  EXPECT_TRUE(saysReady(got[0].second));
}

TEST(NotifySocketTest, EverySocketHasANameOfItsOwn) {
  net::EventLoop loop;
  auto a = NotifySocket::open(loop, [](pid_t, const std::string&) {});
  auto b = NotifySocket::open(loop, [](pid_t, const std::string&) {});
  ASSERT_TRUE(a.ok());
  ASSERT_TRUE(b.ok());
  EXPECT_NE((*a)->address(), (*b)->address());
}

TEST(NotifySocketTest, ReadyIsOneWholeLineOfTheNotification) {
  EXPECT_TRUE(saysReady("READY=1"));
  EXPECT_TRUE(saysReady("READY=1\n"));
  EXPECT_TRUE(saysReady("STATUS=warming up\nREADY=1\nMAINPID=7"));
  EXPECT_FALSE(saysReady(""));
  EXPECT_FALSE(saysReady("STATUS=READY=1"));
  EXPECT_FALSE(saysReady("READY=10"));
  EXPECT_FALSE(saysReady("WATCHDOG=1\nSTOPPING=1\n"));
}

}  // namespace
}  // namespace metawall::launch
