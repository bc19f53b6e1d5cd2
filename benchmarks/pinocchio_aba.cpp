// Times pinocchio::aba and pinocchio::computeABADerivatives on a serialized model:
// pinocchio_aba <model.bin>; prints "<aba us> <aba derivatives us> <checksum>".
#include <pinocchio/multibody.hpp>
#include <pinocchio/serialization.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/aba-derivatives.hpp>
#include <chrono>
#include <cstdio>
int main(int argc, char** argv){
  pinocchio::Model model; model.loadFromBinary(argv[1]);
  pinocchio::Data data(model);
  Eigen::VectorXd q = Eigen::VectorXd::Constant(model.nq, 0.3), v = Eigen::VectorXd::Constant(model.nv, 0.2), tau = Eigen::VectorXd::Constant(model.nv, 1.0);
  int N = 200000; double acc = 0;
  auto a = std::chrono::steady_clock::now();
  for (int k = 0; k < N; ++k) { q[0] += 1e-9; pinocchio::aba(model, data, q, v, tau); acc += data.ddq[8]; }
  auto b = std::chrono::steady_clock::now();
  double t_aba = std::chrono::duration<double, std::micro>(b - a).count() / N;
  int M = N / 4;
  a = std::chrono::steady_clock::now();
  for (int k = 0; k < M; ++k) {
    q[0] += 1e-9;
    pinocchio::computeABADerivatives(model, data, q, v, tau);  // ddq_dq, ddq_dv, Minv (= d ddq / d tau)
    acc += data.ddq_dq(8, 0) + data.ddq_dv(8, 0) + data.Minv(8, 0);
  }
  b = std::chrono::steady_clock::now();
  double t_der = std::chrono::duration<double, std::micro>(b - a).count() / M;
  std::printf("%.4f %.4f %g\n", t_aba, t_der, acc);
}
