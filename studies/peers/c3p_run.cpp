// Driver for LibC3P's C++ solvers on data sets written by axbycz (studies/peers/c3p_chains.py).
// Ours: it calls LibC3P's functions; LibC3P's own code is fetched and built outside this tree:
//   c3p_accuracy_comparison/ of zarathustr/LibC3P, and a CMakeLists.txt beside it with
//   add_executable(c3p_run c3p_run.cpp ${SRC}/solvers.cpp ${SRC}/se3.cpp ${SRC}/lm.cpp
//   ${SRC}/problems.cpp), -O3, C++17, include ${SRC}, link Armadillo (Debian libarmadillo-dev).
// Run: c3p_run FILE 3 > OUT (FILE from `python -m studies.peers.c3p_chains input CHAIN FILE`).
//
// Input (text): a line "<chain> <K>" with chain AXBY_ZCWD or AXYB, then per data set a line
// "<n> <seed>" and n lines of the streams' 4x4 matrices row-major (A B C D, or A B).
// Output (text, stdout): per data set and method one line "k METHOD wall_s cpu_s" and the
// unknowns' 4x4 matrices row-major (X Y Z W, or X Y). arma_rng is seeded per set (restarts).
#include <chrono>
#include <ctime>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "problems.h"
#include "se3.h"
#include "solvers.h"

using namespace pem;

static SE3 read_pose(std::istream& in) {
    double m[16];
    for (double& v : m) in >> v;
    Mat3 R;
    Vec3 t;
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) R(r, c) = m[4 * r + c];
        t(r) = m[4 * r + 3];
    }
    return SE3(R, t);
}

static void write_poses(const std::vector<SE3>& Ts) {
    for (const SE3& T : Ts) {
        Mat4 M = T.matrix();
        for (int r = 0; r < 4; ++r)
            for (int c = 0; c < 4; ++c) std::cout << ' ' << std::setprecision(17) << M(r, c);
    }
    std::cout << '\n';
}

// Times one solve: wall and CPU seconds, printed before the estimates on the set's line.
template <class F>
static void timed(int k, const std::string& method, F solve) {
    auto w0 = std::chrono::steady_clock::now();
    std::clock_t c0 = std::clock();
    std::vector<SE3> Ts = solve();
    double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - w0).count();
    double cpu = double(std::clock() - c0) / CLOCKS_PER_SEC;
    std::cout << k << ' ' << method << ' ' << std::setprecision(9) << wall << ' ' << cpu;
    write_poses(Ts);
}

int main(int argc, char** argv) {
    if (argc < 2) {
        std::cerr << "usage: c3p_run INPUT [restarts]\n";
        return 2;
    }
    std::ifstream in(argv[1]);
    int restarts = argc > 2 ? std::stoi(argv[2]) : 3;
    std::string chain;
    int K = 0;
    in >> chain >> K;
    if (chain != "AXBY_ZCWD" && chain != "AXYB") {
        std::cerr << "unknown chain " << chain << '\n';
        return 2;
    }
    for (int k = 0; k < K; ++k) {
        int n = 0;
        unsigned long seed = 0;
        in >> n >> seed;
        arma::arma_rng::set_seed(seed);
        if (chain == "AXBY_ZCWD") {
            AXBY_ZCWDData d;
            for (int i = 0; i < n; ++i) {
                d.A.push_back(read_pose(in));
                d.B.push_back(read_pose(in));
                d.C.push_back(read_pose(in));
                d.D.push_back(read_pose(in));
            }
            timed(k, "PEM", [&] {
                auto [X, Y, Z, W] = solveAXBY_ZCWD_PEM(d, restarts);
                return std::vector<SE3>{X, Y, Z, W};
            });
        } else {
            AXYBData d;
            for (int i = 0; i < n; ++i) {
                d.A.push_back(read_pose(in));
                d.B.push_back(read_pose(in));
            }
            timed(k, "PEM", [&] {
                auto [X, Y] = solveAXYB_PEM(d, restarts);
                return std::vector<SE3>{X, Y};
            });
            timed(k, "Analytical", [&] {
                auto [X, Y] = solveAXYB_Analytical(d);
                return std::vector<SE3>{X, Y};
            });
        }
    }
    return 0;
}
