// Unit tests for TrayPlanner, and a trace writer that prints the I2C bytes of
// a whole print with tray swaps for the Python motor controller simulator.
// Part of the LayerCode two-tray patch (GPL-2.0-or-later).
//
//   tray_planner_test --unit
//   tray_planner_test --trace SCHEDULE [--swap-cmd L,..] [--jam L,..]
//                     [--jam-resume L,..] [--thickness UM] [--rotation MDEG]
//                     [--home-on-approach]
// SCHEDULE has one character per layer: '0', '1' or '-' (TrayIndex -1).

#include <TrayPlanner.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <set>
#include <sstream>
#include <string>
#include <vector>

using namespace TwoTray;

namespace
{

int failures = 0;
int checks = 0;

#define CHECK(cond) do { ++checks; if (!(cond)) { ++failures; \
    std::fprintf(stderr, "%s:%d: CHECK failed: %s\n", __FILE__, __LINE__, \
                 #cond); } } while (0)

MotorCmd C(uint8_t reg, uint8_t action, int32_t value)
{
    MotorCmd c = {reg, action, value};
    return c;
}

bool Same(const Batch& a, const Batch& b)
{
    if (a.size() != b.size())
        return false;
    for (size_t i = 0; i < a.size(); ++i)
        if (a[i].reg != b[i].reg || a[i].action != b[i].action ||
            (a[i].reg != MC_GENERAL_REG && a[i].value != b[i].value))
            return false;
    return true;
}

int IndexOf(const Batch& b, uint8_t reg, uint8_t action, int32_t value)
{
    for (size_t i = 0; i < b.size(); ++i)
        if (b[i].reg == reg && b[i].action == action && b[i].value == value)
            return (int)i;
    return -1;
}

std::vector<int> Schedule(const char* s)
{
    std::vector<int> v(1, NO_TRAY_CHANGE);
    for (; *s; ++s)
        v.push_back(*s == '-' ? NO_TRAY_CHANGE : *s - '0');
    return v;
}

const MotorCmd INT = {MC_GENERAL_REG, MC_INTERRUPT, 0};

void TestBytes()
{
    std::vector<uint8_t> g = I2CBytes(INT);
    CHECK(g.size() == 1 && g[0] == MC_INTERRUPT);
    std::vector<uint8_t> m = I2CBytes(C(MC_ROT_ACTION_REG, MC_MOVE, -600));
    const uint8_t want[] = {0xA3, 0x01, 0xA8, 0xFD, 0xFF, 0xFF};
    CHECK(m.size() == 6 && std::memcmp(&m[0], want, 6) == 0);
    std::vector<uint8_t> z = I2CBytes(C(MC_Z_ACTION_REG, MC_MOVE, 60000));
    const uint8_t wantZ[] = {0xA5, 0x01, 0x60, 0xEA, 0x00, 0x00};
    CHECK(z.size() == 6 && std::memcmp(&z[0], wantZ, 6) == 0);
}

void TestSwapSequence()
{
    TrayPlanner p;
    p.SetEnabled(true);
    LayerMoves m;  // 60 degrees, 2 mm lift
    Batch b;
    std::string err;
    CHECK(p.PlanSwap(m, 12000, 1, &b, &err));
    Batch want;
    want.push_back(C(MC_ROT_SETTINGS_REG, MC_JERK, 100000));
    want.push_back(C(MC_ROT_SETTINGS_REG, MC_SPEED, 5 * 3600));
    want.push_back(C(MC_ROT_ACTION_REG, MC_MOVE, 600));
    want.push_back(C(MC_Z_SETTINGS_REG, MC_JERK, 100000));
    want.push_back(C(MC_Z_SETTINGS_REG, MC_SPEED, 3000 * 60));
    want.push_back(C(MC_Z_ACTION_REG, MC_MOVE, 60000));
    want.push_back(C(MC_ROT_ACTION_REG, MC_MOVE, 1800));
    want.push_back(C(MC_Z_ACTION_REG, MC_MOVE, -60000));
    want.push_back(C(MC_ROT_ACTION_REG, MC_MOVE, -600));
    want.push_back(INT);
    CHECK(Same(b, want));
    CHECK(p.CurrentTray() == 1);
    // back to tray 0 turns the other way
    CHECK(p.PlanSwap(m, 12000, 0, &b, &err));
    CHECK(IndexOf(b, MC_ROT_ACTION_REG, MC_MOVE, -1800) == 6);
    CHECK(IndexOf(b, MC_ROT_ACTION_REG, MC_MOVE, 1800) == -1);
    CHECK(p.CurrentTray() == 0);
    // refused: same tray, or disabled
    CHECK(!p.PlanSwap(m, 12000, 0, &b, &err));
    TrayPlanner off;
    CHECK(!off.PlanSwap(m, 12000, 1, &b, &err));
    CHECK(err.find("TwoTrayPlate") != std::string::npos);
    // zero rotation: no zero-valued moves are planned
    LayerMoves flat;
    flat.rotationMilliDeg = 0;
    CHECK(p.PlanSwap(flat, 12000, 1, &b, &err));
    for (size_t i = 0; i < b.size(); ++i)
        CHECK(b[i].reg == MC_GENERAL_REG || b[i].value != 0);
}

void TestLiftClamp()
{
    TrayPlanner p;
    p.SetEnabled(true);
    CHECK(p.LiftFor(12000) == 60000);
    CHECK(p.LiftFor(110000) == 50000);
    LayerMoves m;
    Batch b;
    std::string err;
    CHECK(p.PlanSwap(m, 110000, 1, &b, &err));
    CHECK(IndexOf(b, MC_Z_ACTION_REG, MC_MOVE, 50000) >= 0);
    CHECK(IndexOf(b, MC_Z_ACTION_REG, MC_MOVE, -50000) >= 0);
    // 10 mm of headroom is below the 20 mm minimum: refused, tray unchanged
    CHECK(!p.PlanSwap(m, 150000, 0, &b, &err));
    CHECK(err.find("headroom") != std::string::npos);
    CHECK(p.CurrentTray() == 1);
}

void TestApproach()
{
    TrayPlanner p;
    p.SetEnabled(true);
    LayerMoves m;
    Batch a = p.PlanApproach(m, true);
    CHECK(IndexOf(a, MC_ROT_ACTION_REG, MC_HOME, 1200) >= 0);
    CHECK(IndexOf(a, MC_Z_ACTION_REG, MC_MOVE, 25 - 2000) >= 0);
    Batch b;
    std::string err;
    CHECK(p.PlanSwap(m, 5000, 1, &b, &err));
    // on tray 1 the home flag is 180 degrees away: plain move instead
    a = p.PlanApproach(m, true);
    CHECK(IndexOf(a, MC_ROT_ACTION_REG, MC_HOME, 1200) == -1);
    CHECK(IndexOf(a, MC_ROT_ACTION_REG, MC_MOVE, 600) >= 0);
    CHECK(a.back().reg == MC_GENERAL_REG && a.back().action == MC_INTERRUPT);
}

void TestGoHome()
{
    TrayPlanner p;
    p.SetEnabled(true);
    LayerMoves m;
    Batch b;
    std::string err;
    CHECK(p.PlanSwap(m, 5000, 1, &b, &err));
    HomingSettings h;
    Batch home = p.PlanGoHome(h, true, true, false);
    int zHome = IndexOf(home, MC_Z_ACTION_REG, MC_HOME, 330000);
    int rHome = IndexOf(home, MC_ROT_ACTION_REG, MC_HOME, 3600);
    CHECK(zHome >= 0 && rHome > zHome);
    CHECK(IndexOf(home, MC_ROT_ACTION_REG, MC_MOVE, -600) > rHome);
    CHECK(p.CurrentTray() == 0);
    // without rotation homing the tracked tray is kept
    CHECK(p.PlanSwap(m, 5000, 1, &b, &err));
    home = p.PlanGoHome(h, true, false, false);
    CHECK(IndexOf(home, MC_ROT_ACTION_REG, MC_HOME, 3600) == -1);
    CHECK(p.CurrentTray() == 1);
    // demo mode: stay open
    home = p.PlanGoHome(h, false, true, true);
    CHECK(IndexOf(home, MC_ROT_ACTION_REG, MC_MOVE, -600) == -1);
    CHECK(home.back().action != MC_INTERRUPT ||
          home.back().reg != MC_GENERAL_REG);
}

void TestUnJam()
{
    TrayPlanner p;
    p.SetEnabled(true);
    LayerMoves m;
    Batch b;
    std::string err;
    CHECK(p.PlanUnJam(m, 5000, true, &b, &err));
    Batch stock;
    stock.push_back(C(MC_ROT_ACTION_REG, MC_HOME, 3600));
    stock.push_back(C(MC_ROT_ACTION_REG, MC_MOVE, -600));
    stock.push_back(INT);
    CHECK(Same(b, stock));

    Batch s;
    CHECK(p.PlanSwap(m, 5000, 1, &s, &err));
    CHECK(p.PlanUnJam(m, 5000, false, &b, &err));
    int up = IndexOf(b, MC_Z_ACTION_REG, MC_MOVE, 60000);
    int home = IndexOf(b, MC_ROT_ACTION_REG, MC_HOME, 3600);
    int back = IndexOf(b, MC_ROT_ACTION_REG, MC_MOVE, -1800);
    int down = IndexOf(b, MC_Z_ACTION_REG, MC_MOVE, -60000);
    int sep = IndexOf(b, MC_ROT_ACTION_REG, MC_MOVE, -600);
    CHECK(up >= 0 && up < home && home < back && back < down && down < sep);
    CHECK(p.CurrentTray() == 1);
    CHECK(!p.PlanUnJam(m, 150000, true, &b, &err));
    // recovery then swap in one batch still fits the AVR buffer
    Batch swap;
    CHECK(p.PlanUnJam(m, 5000, false, &b, &err));
    CHECK(p.PlanSwap(m, 5000, 0, &swap, &err));
    b.insert(b.end(), swap.begin(), swap.end());
    CHECK(FitsCommandBuffer(b));
    CHECK(p.UnJamExtraSeconds(5000) == 0.0);
}

void TestScheduleAndCommand()
{
    TrayPlanner off;
    std::string err;
    CHECK(!off.LoadSchedule(Schedule("001"), &err));
    CHECK(err.find("layer 3") != std::string::npos);
    CHECK(off.LoadSchedule(Schedule("0-0"), &err));
    CHECK(!off.RequestSwap(true));

    TrayPlanner p;
    p.SetEnabled(true);
    CHECK(!p.LoadSchedule(Schedule("02"), &err));
    CHECK(err.find("TrayIndex 2") != std::string::npos);
    CHECK(p.LoadSchedule(Schedule("0011-0"), &err));
    CHECK(!p.SwapDueAt(2));
    CHECK(p.SwapDueAt(3) && p.DueTray() == 1);
    LayerMoves m;
    Batch b;
    CHECK(p.PlanSwap(m, 5000, p.DueTray(), &b, &err));
    CHECK(!p.SwapDueAt(4));
    CHECK(!p.SwapDueAt(5));   // '-' keeps tray 1
    CHECK(p.SwapDueAt(6) && p.DueTray() == 0);
    CHECK(p.PlanSwap(m, 5000, p.DueTray(), &b, &err));
    CHECK(!p.SwapDueAt(7));   // past the last layer

    // SWAPTRAY on '-' layers
    CHECK(p.LoadSchedule(Schedule("0---0"), &err));
    CHECK(!p.RequestSwap(false));
    CHECK(p.RequestSwap(true) && p.SwapPending());
    CHECK(p.SwapDueAt(2) && p.DueTray() == 1);
    CHECK(p.PlanSwap(m, 5000, 1, &b, &err));
    CHECK(!p.SwapPending());
    CHECK(!p.SwapDueAt(3));
    // an explicit TrayIndex wins and drops the request
    CHECK(p.LoadSchedule(Schedule("11-1"), &err));
    CHECK(p.RequestSwap(true));
    CHECK(!p.SwapDueAt(2));
    CHECK(!p.SwapPending());
    CHECK(!p.SwapDueAt(3));
}

void TestEstimates()
{
    TrayPlanner p;
    p.SetEnabled(true);
    std::string err;
    CHECK(p.LoadSchedule(Schedule("0011001"), &err));
    CHECK(p.RemainingSwaps(0) == 3);
    CHECK(p.RemainingSwaps(1) == 3);
    LayerMoves m;
    Batch b;
    CHECK(p.SwapDueAt(3));
    CHECK(p.PlanSwap(m, 5000, p.DueTray(), &b, &err));
    CHECK(p.RemainingSwaps(3) == 2);
    CHECK(p.SwapDueAt(5));
    CHECK(p.PlanSwap(m, 5000, p.DueTray(), &b, &err));
    CHECK(p.RemainingSwaps(6) == 1);
    CHECK(p.RemainingSwaps(7) == 0);
    CHECK(p.LoadSchedule(Schedule("0----"), &err));
    CHECK(p.RemainingSwaps(1) == 0);
    CHECK(p.RequestSwap(true));
    CHECK(p.RemainingSwaps(1) == 1);
    // 2 x 60 + 180 degrees at 5 RPM = 10 s, 2 x 60 mm at 3 mm/s = 40 s
    double s = p.SwapSeconds(60000, 5000);
    CHECK(s > 49.999 && s < 50.001);
    TrayPlanner q;
    q.SetEnabled(true);
    CHECK(q.PlanSwap(m, 5000, 1, &b, &err));
    double u = q.UnJamExtraSeconds(5000);
    CHECK(u > 57.999 && u < 58.001);
}

void TestStartTurn()
{
    TrayPlanner p;
    p.SetEnabled(true);
    std::string err;
    CHECK(p.LoadSchedule(Schedule("10"), &err));
    CHECK(p.PlanStartTurn() == HALF_TURN);
    CHECK(p.CurrentTray() == 1);
    CHECK(p.PlanStartTurn() == 0);
    HomingSettings h;
    p.PlanGoHome(h, false, true, false);
    CHECK(p.LoadSchedule(Schedule("-0"), &err));
    CHECK(p.PlanStartTurn() == 0);
    TrayPlanner off;
    CHECK(off.PlanStartTurn() == 0);
}

int RunUnitTests()
{
    TestBytes();
    TestSwapSequence();
    TestLiftClamp();
    TestApproach();
    TestGoHome();
    TestUnJam();
    TestScheduleAndCommand();
    TestEstimates();
    TestStartTurn();
    std::printf("%d checks, %d failures\n", checks, failures);
    return failures == 0 ? 0 : 1;
}

// ---- trace of a print, in smith's order of motor commands ----

void Emit(const Batch& b)
{
    for (size_t i = 0; i < b.size(); ++i)
    {
        std::vector<uint8_t> bytes = I2CBytes(b[i]);
        std::printf("W");
        for (size_t k = 0; k < bytes.size(); ++k)
            std::printf(" %02x", bytes[k]);
        std::printf("\n");
    }
}

std::set<int> Layers(const char* list)
{
    std::set<int> s;
    std::stringstream in(list);
    std::string item;
    while (std::getline(in, item, ','))
        if (!item.empty())
            s.insert(std::atoi(item.c_str()));
    return s;
}

// Stand-ins for upstream's Separate and start position moves (the
// hardware-independent parts of Motor.cpp are not available here).
Batch Separate(const LayerMoves& m)
{
    Batch b;
    b.push_back(C(MC_ROT_SETTINGS_REG, MC_JERK, 100000));
    b.push_back(C(MC_ROT_SETTINGS_REG, MC_SPEED, 12 * 3600));
    if (m.rotationMilliDeg / 100 != 0)
        b.push_back(C(MC_ROT_ACTION_REG, MC_MOVE, -m.rotationMilliDeg / 100));
    b.push_back(C(MC_Z_SETTINGS_REG, MC_JERK, 100000));
    b.push_back(C(MC_Z_SETTINGS_REG, MC_SPEED, 3000 * 60));
    b.push_back(C(MC_Z_ACTION_REG, MC_MOVE, m.zLiftMicrons));
    b.push_back(INT);
    return b;
}

int WriteTrace(int argc, char** argv)
{
    const char* schedule = argv[2];
    std::set<int> swapCmd, jam, jamResume;
    LayerMoves m;
    bool homeOnApproach = false;
    for (int i = 3; i < argc; ++i)
    {
        std::string a = argv[i];
        const char* v = i + 1 < argc ? argv[i + 1] : "";
        if (a == "--swap-cmd") { swapCmd = Layers(v); ++i; }
        else if (a == "--jam") { jam = Layers(v); ++i; }
        else if (a == "--jam-resume") { jamResume = Layers(v); ++i; }
        else if (a == "--thickness") { m.layerThicknessMicrons = std::atoi(v); ++i; }
        else if (a == "--rotation") { m.rotationMilliDeg = std::atoi(v); ++i; }
        else if (a == "--home-on-approach") homeOnApproach = true;
        else { std::fprintf(stderr, "unknown option %s\n", a.c_str()); return 2; }
    }

    TrayPlanner p;
    p.SetEnabled(true);
    std::string err;
    std::vector<int> sched = Schedule(schedule);
    int n = (int)sched.size() - 1;
    if (!p.LoadSchedule(sched, &err))
    {
        std::fprintf(stderr, "%s\n", err.c_str());
        return 2;
    }
    HomingSettings h;

    // the tray each layer must be exposed on, worked out independently of
    // the planner: explicit TrayIndex, else toggled by a SWAPTRAY
    std::vector<int> expected(n + 1, 0);
    int tray = 0;
    bool pending = false;
    for (int layer = 1; layer <= n; ++layer)
    {
        if (sched[layer] >= 0)
            tray = sched[layer];
        else if (pending)
            tray = 1 - tray;
        pending = false;
        expected[layer] = tray;
        if (swapCmd.count(layer))
            pending = true;
    }

    std::printf("# GoToStartPosition\n");
    Batch start;
    start.push_back(C(MC_GENERAL_REG, MC_ENABLE, 0));
    Batch home = p.PlanGoHome(h, false, true, false);
    start.insert(start.end(), home.begin(), home.end());
    start.push_back(C(MC_ROT_SETTINGS_REG, MC_JERK, 100000));
    start.push_back(C(MC_ROT_SETTINGS_REG, MC_SPEED, 5 * 3600));
    start.push_back(C(MC_ROT_ACTION_REG, MC_MOVE, 600));
    int turn = p.PlanStartTurn();
    if (turn != 0)
        start.push_back(C(MC_ROT_ACTION_REG, MC_MOVE, turn));
    start.push_back(C(MC_Z_SETTINGS_REG, MC_JERK, 100000));
    start.push_back(C(MC_Z_SETTINGS_REG, MC_SPEED, 3000 * 60));
    start.push_back(C(MC_Z_ACTION_REG, MC_MOVE, h.zStartPositionMicrons));
    start.push_back(INT);
    Emit(start);

    int z = 0;
    for (int layer = 1; layer <= n; ++layer)
    {
        std::printf("E %d %d %d\n", layer, expected[layer],
                    layer == 1 ? 0 : m.layerThicknessMicrons);
        if (swapCmd.count(layer))
            p.RequestSwap(true);
        std::printf("# Separate %d\n", layer);
        Emit(Separate(m));
        int platform = z + m.zLiftMicrons;
        bool resumed = false;
        if (jam.count(layer))
        {
            std::printf("# Unjamming\n");
            Batch b;
            if (!p.PlanUnJam(m, platform, true, &b, &err))
            {
                std::fprintf(stderr, "%s\n", err.c_str());
                return 2;
            }
            Emit(b);
        }
        if (jamResume.count(layer))
        {
            std::printf("# Jammed, resumed\n");
            Batch b;
            if (!p.PlanUnJam(m, platform, false, &b, &err))
            {
                std::fprintf(stderr, "%s\n", err.c_str());
                return 2;
            }
            if (p.SwapDueAt(layer + 1))
            {
                Batch s;
                if (!p.PlanSwap(m, platform, p.DueTray(), &s, &err))
                {
                    std::fprintf(stderr, "%s\n", err.c_str());
                    return 2;
                }
                b.insert(b.end(), s.begin(), s.end());
                Emit(b);
                std::printf("# Approach\n");
                Emit(p.PlanApproach(m, homeOnApproach));
            }
            else
            {
                Batch a = p.PlanApproach(m, homeOnApproach);
                b.insert(b.end(), a.begin(), a.end());
                Emit(b);
            }
            resumed = true;
        }
        if (!resumed)
        {
            if (p.SwapDueAt(layer + 1))
            {
                std::printf("# SwappingTray before layer %d\n", layer + 1);
                Batch s;
                if (!p.PlanSwap(m, platform, p.DueTray(), &s, &err))
                {
                    std::fprintf(stderr, "%s\n", err.c_str());
                    return 2;
                }
                Emit(s);
            }
            std::printf("# Approach\n");
            Emit(p.PlanApproach(m, homeOnApproach));
        }
        z += m.layerThicknessMicrons;
    }
    std::printf("# GoHomeWithoutRotateHome\n");
    Emit(p.PlanGoHome(h, true, false, false));
    return 0;
}

}  // namespace

int main(int argc, char** argv)
{
    if (argc >= 2 && std::strcmp(argv[1], "--unit") == 0)
        return RunUnitTests();
    if (argc >= 3 && std::strcmp(argv[1], "--trace") == 0)
        return WriteTrace(argc, argv);
    std::fprintf(stderr, "usage: %s --unit | --trace SCHEDULE [options]\n",
                 argv[0]);
    return 2;
}
