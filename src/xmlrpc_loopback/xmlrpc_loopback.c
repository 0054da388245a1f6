/* libvs_grasping_xmlrpc_loopback.so: puts roscpp's XML-RPC server on loopback when ROS_IP or
 * ROS_HOSTNAME say so (LD_PRELOAD; env.sh and the benchmark workers preload it).
 *
 * Why: ROS 1 has no authentication, so every port a node opens on a network interface lets
 * anyone on that network command the arm. With ROS_IP=127.* (or localhost) or
 * ROS_HOSTNAME=localhost, rospy binds everything to loopback and roscpp binds its TCPROS server
 * there (ros::Transport::isOnlyLocalhostAllowed), but xmlrpcpp's XmlRpcSocket::bind(int fd,
 * int port) always binds INADDR_ANY / in6addr_any (ros_comm 1.15, Debian 12's and Noetic's), so
 * every roscpp node -- rosout, robot_state_publisher, servo_node -- still listens on all
 * interfaces. This library defines that one function under its C++ symbol name
 * (libxmlrpcpp calls it through its PLT, so the preloaded definition wins) and binds to the
 * loopback address of the socket's family under the same rule as roscpp's Transport; otherwise
 * it does what the original does. Plain C and only libc: preloaded into processes that do not
 * use ROS it changes nothing. */
#include <netinet/in.h>
#include <stdbool.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>

/* roscpp's rule (transport.cpp): ROS_HOSTNAME=localhost, or ROS_IP localhost / 127.*; plus ::1 */
static bool only_localhost(void)
{
  const char *host = getenv("ROS_HOSTNAME");
  const char *ip = getenv("ROS_IP");
  if (host && strcmp(host, "localhost") == 0)
    return true;
  return ip && (strcmp(ip, "localhost") == 0 || strncmp(ip, "127.", 4) == 0
                || strcmp(ip, "::1") == 0);
}

/* bool XmlRpc::XmlRpcSocket::bind(int fd, int port) */
bool _ZN6XmlRpc12XmlRpcSocket4bindEii(int fd, int port)
{
  struct sockaddr_storage ss;
  socklen_t len = sizeof(ss);
  int family = AF_INET;
  /* xmlrpcpp made the socket AF_INET6 when ROS_IPV6=on: an unbound socket reports its family */
  memset(&ss, 0, sizeof(ss));
  if (getsockname(fd, (struct sockaddr *)&ss, &len) == 0 && ss.ss_family == AF_INET6)
    family = AF_INET6;
  bool local = only_localhost();
  memset(&ss, 0, sizeof(ss));
  if (family == AF_INET6)
  {
    struct sockaddr_in6 *a = (struct sockaddr_in6 *)&ss;
    a->sin6_family = AF_INET6;
    a->sin6_addr = local ? in6addr_loopback : in6addr_any;
    a->sin6_port = htons((unsigned short)port);
    len = sizeof(*a);
  }
  else
  {
    struct sockaddr_in *a = (struct sockaddr_in *)&ss;
    a->sin_family = AF_INET;
    a->sin_addr.s_addr = htonl(local ? INADDR_LOOPBACK : INADDR_ANY);
    a->sin_port = htons((unsigned short)port);
    len = sizeof(*a);
  }
  return bind(fd, (struct sockaddr *)&ss, len) == 0;
}
