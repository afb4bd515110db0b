// AdmissionGate: slots, first-come-first-served hand-over, and waiters that
// give up at their deadline without leaking a slot.

#include "query/admission.h"

#include <atomic>
#include <chrono>
#include <mutex>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "graph/util/error.h"

namespace mcoo::query {
namespace {

using namespace std::chrono_literals;

void WaitUntilWaiting(const AdmissionGate& gate, size_t count) {
  const auto until = std::chrono::steady_clock::now() + 10s;
  while (gate.waiting() < count && std::chrono::steady_clock::now() < until) {
    std::this_thread::sleep_for(1ms);
  }
  ASSERT_EQ(gate.waiting(), count);
}

TEST(AdmissionGate, SlotsAdmitWithoutWaiting) {
  AdmissionGate gate(2);
  EXPECT_EQ(gate.slots(), 2);
  EXPECT_TRUE(gate.Enter(Deadline()));
  EXPECT_TRUE(gate.Enter(Deadline()));
  // Full: a request with an expired deadline is refused at once.
  EXPECT_FALSE(gate.Enter(Deadline::After(0ms)));
  gate.Leave();
  EXPECT_TRUE(gate.Enter(Deadline::After(0ms)));
  gate.Leave();
  gate.Leave();
  EXPECT_THROW(AdmissionGate(0), InputError);
}

TEST(AdmissionGate, WaitersAreAdmittedInArrivalOrder) {
  AdmissionGate gate(1);
  ASSERT_TRUE(gate.Enter(Deadline()));
  std::mutex mutex;
  std::vector<int> order;
  std::vector<std::thread> waiters;
  for (int i = 0; i < 5; ++i) {
    waiters.emplace_back([&, i] {
      ASSERT_TRUE(gate.Enter(Deadline()));
      {
        std::lock_guard<std::mutex> lock(mutex);
        order.push_back(i);
      }
      gate.Leave();
    });
    // Queue them one after another.
    WaitUntilWaiting(gate, static_cast<size_t>(i) + 1);
  }
  gate.Leave();
  for (std::thread& waiter : waiters) waiter.join();
  EXPECT_EQ(order, (std::vector<int>{0, 1, 2, 3, 4}));
  EXPECT_EQ(gate.waiting(), 0u);
  // Every slot came back.
  EXPECT_TRUE(gate.Enter(Deadline::After(0ms)));
  gate.Leave();
}

TEST(AdmissionGate, WaiterGivesUpAtItsDeadlineAndOthersGoOn) {
  AdmissionGate gate(1);
  ASSERT_TRUE(gate.Enter(Deadline()));
  std::atomic<bool> patient_admitted{false};
  std::thread patient([&] {
    ASSERT_TRUE(gate.Enter(Deadline()));
    patient_admitted = true;
    gate.Leave();
  });
  WaitUntilWaiting(gate, 1);
  // Queued behind the patient one, gives up after 30 ms.
  const auto start = std::chrono::steady_clock::now();
  EXPECT_FALSE(gate.Enter(Deadline::After(30ms)));
  EXPECT_GE(std::chrono::steady_clock::now() - start, 30ms);
  EXPECT_EQ(gate.waiting(), 1u);  // only the patient one is left
  EXPECT_FALSE(patient_admitted);
  gate.Leave();
  patient.join();
  EXPECT_TRUE(patient_admitted);
  EXPECT_TRUE(gate.Enter(Deadline::After(0ms)));
  gate.Leave();
}

TEST(AdmissionGate, PassHoldsASlotAndNamesTheRequestWhenLate) {
  AdmissionGate gate(1);
  {
    const AdmissionGate::Pass pass(gate, Deadline(), "search");
    EXPECT_FALSE(gate.Enter(Deadline::After(0ms)));
    try {
      const AdmissionGate::Pass late(gate, Deadline::After(5ms), "search");
      ADD_FAILURE() << "admitted while the only slot is held";
    } catch (const DeadlineExceededError& error) {
      EXPECT_NE(std::string(error.what()).find("search"), std::string::npos) << error.what();
      EXPECT_NE(std::string(error.what()).find("5 ms"), std::string::npos) << error.what();
    }
  }
  // Released on scope exit.
  EXPECT_TRUE(gate.Enter(Deadline::After(0ms)));
  gate.Leave();
}

}  // namespace
}  // namespace mcoo::query
